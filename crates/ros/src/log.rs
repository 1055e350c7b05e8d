//! `/rosout` logging that fills rcl_interfaces/msg/Log as rclcpp does: `RCLCPP_INFO(logger, ...)`
//! records the caller's `__FILE__`, `__LINE__` and `__func__`, and `rqt_console` and
//! `ros2 topic echo /rosout` show all three. [`RosNode`](crate::RosNode)'s plain methods get file
//! and line from `#[track_caller]`, but Rust has no caller-function name, so these macros, like
//! rclcpp's, expand at the call site and name the enclosing function there:
//!
//! ```text
//! ros_info!(node, "{task} with body {body}");   // function "serve", file and line of this line
//! ros_warn!(node, "parameter {name}: {e:#}");
//! ros_error!(node, "{e:#}");
//! ros_drop_input!(node, "bad command", &e.to_string());
//! for (name, value) in ros_drain!(node) { /* ... */ }
//! ```
//!
//! The function name comes from the known trick: the type name of an `fn` item declared inside
//! the enclosing function is that function's path plus `::f` (`softmanip_simulator_node::serve::
//! {{closure}}::f` in an async fn, which is a closure to the compiler). [`function_name`] trims
//! `::f` and the `{{closure}}` segments and keeps the last segment (`serve`); see there why.
//!
//! `ros_drop_input!` and `ros_drain!` pass their caller's function through to the helpers, whose
//! lines already carry the caller's file and line (`#[track_caller]`): the three fields name one
//! place, the one a reader of the log should look at, rather than a helper's name beside its
//! caller's file and line.

/// The bare name of the function that `type_name` of an `fn f` item nested in it names, as the
/// macros of this module pass it: `softmanip_intrinsic_node::serve::{{closure}}::f` → `serve`,
/// `<a::B as c::D>::method::f` → `method`.
///
/// The last path segment rather than the full path, because that is what rclcpp logs: `__func__`
/// is the bare function name (neither namespace nor class), so `rqt_console`'s Function column
/// and filters show `serve` for our nodes as they show `on_timer` for an rclcpp one; the module
/// is already in the record's `file` field and the node in its `name`.
pub fn function_name(nested_fn: &'static str) -> &'static str {
    let mut path = nested_fn.strip_suffix("::f").unwrap_or(nested_fn);
    // Closures, async fn and async block bodies: `{{closure}}` (and any other `{{...}}` segment
    // rustc names a body by) stands between the function and the nested item.
    while let Some(rest) = path
        .strip_suffix("}}")
        .and_then(|p| p.rfind("::{{").map(|at| &p[..at]))
    {
        path = rest;
    }
    // The segments before the last may hold `::` inside `<...>` (`<a::B as c::D>::method`);
    // the function's own name does not.
    path.rsplit("::").next().unwrap_or(path)
}

/// The bare name of the enclosing function (see [`function_name`]), as a `&'static str`.
#[macro_export]
macro_rules! ros_function {
    () => {{
        fn f() {}
        $crate::log::function_name(::core::any::type_name_of_val(&f))
    }};
}

/// Logs a `format!` message at `level` on the node's `/rosout` (and stderr) with the enclosing
/// function's name and this line's file and line: `ros_log!(node, LogLevel::Info, "x = {x}")`.
#[macro_export]
macro_rules! ros_log {
    ($node:expr, $level:expr, $($arg:tt)+) => {
        $node.log_from($level, $crate::ros_function!(), &::std::format!($($arg)+))
    };
}

/// `RCLCPP_INFO`: `ros_info!(node, "fmt {}", x)`.
#[macro_export]
macro_rules! ros_info {
    ($node:expr, $($arg:tt)+) => {
        $crate::ros_log!($node, $crate::ros2_client::log::LogLevel::Info, $($arg)+)
    };
}

/// `RCLCPP_WARN`: `ros_warn!(node, "fmt {}", x)`.
#[macro_export]
macro_rules! ros_warn {
    ($node:expr, $($arg:tt)+) => {
        $crate::ros_log!($node, $crate::ros2_client::log::LogLevel::Warn, $($arg)+)
    };
}

/// `RCLCPP_ERROR`: `ros_error!(node, "fmt {}", x)`.
#[macro_export]
macro_rules! ros_error {
    ($node:expr, $($arg:tt)+) => {
        $crate::ros_log!($node, $crate::ros2_client::log::LogLevel::Error, $($arg)+)
    };
}

/// [`RosNode::drop_input_from`](crate::RosNode::drop_input_from), its warning naming the enclosing
/// function: `ros_drop_input!(node, "bad command", &detail)`.
#[macro_export]
macro_rules! ros_drop_input {
    ($node:expr, $reason:expr, $detail:expr $(,)?) => {
        $node.drop_input_from($crate::ros_function!(), $reason, $detail)
    };
}

/// [`RosNode::drain_from`](crate::RosNode::drain_from), its lines naming the enclosing function:
/// `for (name, value) in ros_drain!(node) { .. }`.
#[macro_export]
macro_rules! ros_drain {
    ($node:expr $(,)?) => {
        $node.drain_from($crate::ros_function!())
    };
}

#[cfg(test)]
mod tests {
    use ros2_client::log::LogLevel;

    use super::function_name;

    fn plain() -> &'static str {
        crate::ros_function!()
    }

    async fn serve() -> (&'static str, &'static str, &'static str) {
        let closure = || crate::ros_function!();
        let in_closure = closure();
        let in_block = async { crate::ros_function!() }.await;
        (crate::ros_function!(), in_closure, in_block)
    }

    struct Shell<T>(T);

    impl<T> Shell<T> {
        fn method(&self) -> &'static str {
            crate::ros_function!()
        }
    }

    impl std::fmt::Display for Shell<u8> {
        fn fmt(&self, out: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            out.write_str(crate::ros_function!())
        }
    }

    fn generic<M: Default>() -> (M, &'static str) {
        (M::default(), crate::ros_function!())
    }

    #[test]
    fn the_macro_names_the_enclosing_function_as_rclcpps_func() {
        assert_eq!(plain(), "plain");
        let runtime = tokio::runtime::Builder::new_current_thread()
            .build()
            .unwrap();
        assert_eq!(runtime.block_on(serve()), ("serve", "serve", "serve"));
        assert_eq!(Shell(1).method(), "method");
        assert_eq!(Shell(1u8).to_string(), "fmt");
        assert_eq!(generic::<Vec<String>>().1, "generic");
        let closure = || crate::ros_function!();
        assert_eq!(
            closure(),
            "the_macro_names_the_enclosing_function_as_rclcpps_func"
        );
    }

    /// Stands in for a `RosNode`: what the macros hand `log_from`, and the place `#[track_caller]`
    /// sees.
    #[derive(Default)]
    struct Sink(std::cell::RefCell<Vec<(LogLevel, String, String, String)>>);

    impl Sink {
        #[track_caller]
        fn log_from(&self, level: LogLevel, function: &str, message: &str) {
            let at = std::panic::Location::caller();
            self.0.borrow_mut().push((
                level,
                function.to_owned(),
                message.to_owned(),
                format!("{}:{}", at.file(), at.line()),
            ));
        }
    }

    #[test]
    fn the_macros_pass_function_message_and_the_call_sites_file_and_line() {
        let sink = Sink::default();
        let x = 7;
        let line = line!() + 1;
        crate::ros_info!(sink, "x = {x}, {}", x + 1);
        crate::ros_warn!(sink, "plain");
        crate::ros_error!(&sink, "{x:>3}",);
        let here = |l: u32| format!("{}:{l}", file!());
        assert_eq!(
            sink.0.into_inner(),
            [
                (LogLevel::Info, "x = 7, 8", line),
                (LogLevel::Warn, "plain", line + 1),
                (LogLevel::Error, "  7", line + 2),
            ]
            .map(|(level, message, l)| (
                level,
                "the_macros_pass_function_message_and_the_call_sites_file_and_line".to_owned(),
                message.to_owned(),
                here(l),
            ))
        );
    }

    #[test]
    fn type_names_trim_to_the_last_segment() {
        for (type_name, function) in [
            ("softmanip_intrinsic_node::serve::{{closure}}::f", "serve"),
            ("softmanip_simulator_node::run::f", "run"),
            ("a::serve::{{closure}}::{{closure}}::f", "serve"),
            ("a::S<alloc::vec::Vec<u8>>::method::f", "method"),
            (
                "<a::S<u8> as core::fmt::Display>::fmt::{{closure}}::f",
                "fmt",
            ),
            ("main::f", "main"),
        ] {
            assert_eq!(function_name(type_name), function, "{type_name}");
        }
    }
}
