//! The node's parameter table and the six rcl_interfaces parameter services that serve it
//! (with `/parameter_events` on every change), as rclcpp's parameter services answer.

use super::*;

/// The declared parameters, their current values, and what the services report back to the
/// node's main task.
pub(super) struct ParameterTable {
    pub(super) decls: BTreeMap<String, ParamDecl>,
    pub(super) values: Mutex<BTreeMap<String, ParameterValue>>,
    pub(super) events: Publisher<raw::ParameterEvent>,
    pub(super) node_name: String,
    pub(super) changes: Mutex<mpsc::Sender<(String, ParameterValue)>>,
    pub(super) refusals: Mutex<mpsc::Sender<String>>,
}

impl ParameterTable {
    pub(super) fn get(&self, name: &str) -> Option<ParameterValue> {
        self.values
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get(name)
            .cloned()
    }

    pub(super) fn check(
        &self,
        name: &str,
        value: ParameterValue,
    ) -> Result<ParameterValue, String> {
        let Some(decl) = self.decls.get(name) else {
            return Err(format!("parameter {name:?} is not declared"));
        };
        let value = coerce(&decl.default, value);
        if !decl.dynamic {
            return Err(format!(
                "parameter {name} is read-only: it cannot change while the node runs"
            ));
        }
        decl.accept(&value)
            .map_err(|why| format!("parameter {name} {why}"))?;
        Ok(value)
    }

    pub(super) fn publish(&self, new: Vec<raw::Parameter>, changed: Vec<raw::Parameter>) {
        let event = raw::ParameterEvent {
            stamp: builtin_interfaces::Time::now(),
            node: self.node_name.clone(),
            new_parameters: new,
            changed_parameters: changed,
            deleted_parameters: Vec::new(),
        };
        // A lost event is not worth failing a parameter change for; the value is set.
        let _ = self.events.publish(event);
    }

    /// Validates every value first, then applies all of them and announces them in one event.
    pub(super) fn set_all(&self, params: Vec<raw::Parameter>) -> Vec<Result<(), String>> {
        let checked: Vec<Result<(String, ParameterValue), String>> = params
            .into_iter()
            .map(|p| {
                let value = ParameterValue::from(p.value);
                self.check(&p.name, value).map(|v| (p.name, v))
            })
            .collect();
        let mut changed = Vec::new();
        let mut results = Vec::with_capacity(checked.len());
        for item in checked {
            match item {
                Ok((name, value)) => {
                    self.values
                        .lock()
                        .unwrap_or_else(|e| e.into_inner())
                        .insert(name.clone(), value.clone());
                    changed.push(raw::Parameter {
                        name: name.clone(),
                        value: value.clone().into(),
                    });
                    if let Ok(tx) = self.changes.lock() {
                        let _ = tx.send((name, value));
                    }
                    results.push(Ok(()));
                }
                Err(why) => {
                    if let Ok(tx) = self.refusals.lock() {
                        let _ = tx.send(why.clone());
                    }
                    results.push(Err(why));
                }
            }
        }
        if !changed.is_empty() {
            self.publish(Vec::new(), changed);
        }
        results
    }

    /// rclcpp's ListParameters: names under the prefixes, at most `depth` levels deep (0 = all).
    pub(super) fn list(&self, request: &ListParametersRequest) -> ListParametersResult {
        let within =
            |s: &str| request.depth == 0 || (s.matches('.').count() as u64) < request.depth;
        let mut result = ListParametersResult {
            names: Vec::new(),
            prefixes: Vec::new(),
        };
        for name in self.decls.keys() {
            let listed = if request.prefixes.is_empty() {
                within(name)
            } else {
                request.prefixes.iter().any(|prefix| {
                    name == prefix
                        || name
                            .strip_prefix(prefix.as_str())
                            .and_then(|rest| rest.strip_prefix('.'))
                            .is_some_and(|rest| within(&format!(".{rest}")))
                })
            };
            if listed {
                result.names.push(name.clone());
                if let Some((prefix, _)) = name.rsplit_once('.') {
                    if !result.prefixes.iter().any(|p| p == prefix) {
                        result.prefixes.push(prefix.to_owned());
                    }
                }
            }
        }
        result
    }
}

pub(super) type ServerOf<Req, Resp> = Server<Req, Resp>;

/// The six rcl_interfaces parameter services of one node.
pub(super) struct ParameterServers {
    get: ServerOf<GetParametersRequest, GetParametersResponse>,
    get_types: ServerOf<GetParameterTypesRequest, GetParameterTypesResponse>,
    set: ServerOf<SetParametersRequest, SetParametersResponse>,
    set_atomically: ServerOf<SetParametersRequest, SetParametersAtomicallyResponse>,
    list: ServerOf<ListParametersRequest, ListParametersResponse>,
    describe: ServerOf<DescribeParametersRequest, DescribeParametersResponse>,
}

impl ParameterServers {
    pub(super) fn create(node: &mut Node, fqn: &str) -> Result<Self> {
        // rclcpp's services QoS: Reliable, Volatile, KeepLast(10).
        let qos = qos::rclcpp_default();
        // ros2-client's services put the request id in the RTPS inline QoS, the way rmw_fastrtps
        // (ROS 2's default middleware) does.
        let mapping = ServiceMapping::Enhanced;
        macro_rules! server {
            ($service:literal, $type:literal) => {
                node.create_server(
                    mapping,
                    &Name::new(fqn, $service).map_err(|e| anyhow!("service name: {e}"))?,
                    &ServiceTypeName::new("rcl_interfaces", $type),
                    qos.clone(),
                    qos.clone(),
                )
                .map_err(|e| anyhow!("creating the {} service: {e}", $service))?
            };
        }
        Ok(ParameterServers {
            get: server!("get_parameters", "GetParameters"),
            get_types: server!("get_parameter_types", "GetParameterTypes"),
            set: server!("set_parameters", "SetParameters"),
            set_atomically: server!("set_parameters_atomically", "SetParametersAtomically"),
            list: server!("list_parameters", "ListParameters"),
            describe: server!("describe_parameters", "DescribeParameters"),
        })
    }

    /// Answers requests until the node's tasks are dropped.
    pub(super) async fn serve(self, table: Arc<ParameterTable>) {
        let mut get = self.get.receive_request_stream();
        let mut get_types = self.get_types.receive_request_stream();
        let mut set = self.set.receive_request_stream();
        let mut set_atomically = self.set_atomically.receive_request_stream();
        let mut list = self.list.receive_request_stream();
        let mut describe = self.describe.receive_request_stream();
        // A failed reply only loses that reply; the caller times out and may ask again.
        loop {
            futures::select! {
                request = get.select_next_some() => if let Ok((id, request)) = request {
                    let values = request.names.iter()
                        .map(|n| table.get(n).unwrap_or(ParameterValue::NotSet).into())
                        .collect();
                    let _ = self.get.async_send_response(id, GetParametersResponse { values }).await;
                },
                request = get_types.select_next_some() => if let Ok((id, request)) = request {
                    let values = request.names.iter()
                        .map(|n| ParameterValue::to_parameter_type_raw(&table.get(n).unwrap_or(ParameterValue::NotSet)))
                        .collect();
                    let _ = self.get_types.async_send_response(id, GetParameterTypesResponse { values }).await;
                },
                request = set.select_next_some() => if let Ok((id, request)) = request {
                    // Each parameter on its own, as rclcpp's set_parameters does.
                    let results = request.parameter.into_iter()
                        .map(|p| table.set_all(vec![p]).remove(0).into())
                        .collect();
                    let _ = self.set.async_send_response(id, SetParametersResponse { results }).await;
                },
                request = set_atomically.select_next_some() => if let Ok((id, request)) = request {
                    let result = atomically(&table, request.parameter).into();
                    let _ = self.set_atomically.async_send_response(id, SetParametersAtomicallyResponse { result }).await;
                },
                request = list.select_next_some() => if let Ok((id, request)) = request {
                    let result = table.list(&request);
                    let _ = self.list.async_send_response(id, ListParametersResponse { result }).await;
                },
                request = describe.select_next_some() => if let Ok((id, request)) = request {
                    let values = request.names.iter().map(|n| match table.decls.get(n) {
                        Some(decl) => decl.descriptor(),
                        None => raw::ParameterDescriptor {
                            name: n.clone(), r#type: 0, description: String::new(),
                            additional_constraints: String::new(), read_only: false,
                            dynamic_typing: false, floating_point_range: vec![], integer_range: vec![],
                        },
                    }).collect();
                    let _ = self.describe.async_send_response(id, DescribeParametersResponse { values }).await;
                },
            }
        }
    }
}

/// All or nothing: every value is checked before any is set.
pub(super) fn atomically(
    table: &ParameterTable,
    params: Vec<raw::Parameter>,
) -> Result<(), String> {
    for p in &params {
        table.check(&p.name, ParameterValue::from(p.value.clone()))?;
    }
    match table.set_all(params).into_iter().find_map(Result::err) {
        Some(why) => Err(why),
        None => Ok(()),
    }
}
