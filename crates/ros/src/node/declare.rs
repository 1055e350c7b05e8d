//! Parameter declarations: a parameter's name, default, description, range and whether it may
//! change at run time, and the checks a new value passes.

use super::*;

/// Checks a value for one parameter; `Err` says why it is refused.
pub type Check = fn(&ParameterValue) -> Result<(), String>;

/// A numeric range, as DescribeParameters reports it (`ros2 param describe`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamRange {
    Integer { from: i64, to: i64 },
    Double { from: f64, to: f64 },
}

/// One declared parameter: default, check, range, description, and whether it may change while
/// the node runs (a fixed one is read-only, as rclcpp reports a `read_only` descriptor).
#[derive(Clone)]
pub struct ParamDecl {
    pub name: &'static str,
    pub default: ParameterValue,
    pub check: Check,
    pub range: Option<ParamRange>,
    pub constraints: &'static str,
    pub dynamic: bool,
    pub description: &'static str,
}

impl ParamDecl {
    pub fn fixed(name: &'static str, default: ParameterValue, description: &'static str) -> Self {
        ParamDecl {
            name,
            default,
            check: any_value,
            range: None,
            constraints: "",
            dynamic: false,
            description,
        }
    }

    /// A check that no range can express; say it in words with [`ParamDecl::constraints`].
    pub fn checked(mut self, check: Check) -> Self {
        self.check = check;
        self
    }

    /// What `ros2 param describe` shows as additional constraints.
    pub fn constraints(mut self, text: &'static str) -> Self {
        self.constraints = text;
        self
    }

    /// An integer ≥ `from`.
    pub fn at_least_int(self, from: i64) -> Self {
        self.int_range(from, i64::MAX)
    }

    /// A finite number ≥ `from`.
    pub fn at_least(self, from: f64) -> Self {
        self.double_range(from, f64::MAX)
    }

    /// An integer in `from..=to`.
    pub fn int_range(mut self, from: i64, to: i64) -> Self {
        self.range = Some(ParamRange::Integer { from, to });
        self
    }

    /// A finite number in `from..=to`.
    pub fn double_range(mut self, from: f64, to: f64) -> Self {
        self.range = Some(ParamRange::Double { from, to });
        self
    }

    pub fn dynamic(mut self) -> Self {
        self.dynamic = true;
        self
    }

    /// Type, range and custom check, in that order; `Err` says why a value is refused.
    pub(super) fn accept(&self, value: &ParameterValue) -> Result<(), String> {
        if !same_kind(&self.default, value) {
            return Err(format!(
                "expected a value like {:?}, got {value:?}",
                self.default
            ));
        }
        match (self.range, value) {
            (Some(ParamRange::Integer { from, to }), ParameterValue::Integer(i))
                if !(from..=to).contains(i) =>
            {
                return Err(format!("must be an integer in [{from}, {to}], got {i}"));
            }
            (Some(ParamRange::Double { from, to }), ParameterValue::Double(x))
                if !(x.is_finite() && (from..=to).contains(x)) =>
            {
                return Err(format!("must be a number in [{from}, {to}], got {x}"));
            }
            _ => {}
        }
        (self.check)(value)
    }

    pub(super) fn descriptor(&self) -> raw::ParameterDescriptor {
        let (integer_range, floating_point_range) = match self.range {
            Some(ParamRange::Integer { from, to }) => (
                vec![raw::IntegerRange {
                    from_value: from,
                    to_value: to,
                    step: 0,
                }],
                vec![],
            ),
            Some(ParamRange::Double { from, to }) => (
                vec![],
                vec![raw::FloatingPointRange {
                    from_value: from,
                    to_value: to,
                    step: 0.0,
                }],
            ),
            None => (vec![], vec![]),
        };
        raw::ParameterDescriptor {
            name: self.name.to_owned(),
            r#type: ParameterValue::to_parameter_type_raw(&self.default),
            description: self.description.to_owned(),
            additional_constraints: self.constraints.to_owned(),
            read_only: !self.dynamic,
            dynamic_typing: false,
            floating_point_range,
            integer_range,
        }
    }
}

pub fn any_value(_: &ParameterValue) -> Result<(), String> {
    Ok(())
}

pub(super) fn same_kind(a: &ParameterValue, b: &ParameterValue) -> bool {
    std::mem::discriminant(a) == std::mem::discriminant(b)
}

/// rcl reads `-p x:=1` as an integer; a double parameter accepts it as a double.
pub(super) fn coerce(declared: &ParameterValue, value: ParameterValue) -> ParameterValue {
    match (declared, value) {
        (ParameterValue::Double(_), ParameterValue::Integer(i)) => ParameterValue::Double(i as f64),
        (ParameterValue::DoubleArray(_), ParameterValue::IntegerArray(v)) => {
            ParameterValue::DoubleArray(v.into_iter().map(|i| i as f64).collect())
        }
        (_, value) => value,
    }
}

/// rclcpp and rclpy declare `use_sim_time` on every node; tools expect to find it.
pub(super) fn use_sim_time() -> ParamDecl {
    ParamDecl::fixed(
        "use_sim_time",
        ParameterValue::Boolean(false),
        "accepted for compatibility; softmanip nodes pair messages by step index, not by /clock",
    )
    .dynamic()
}
