//! The role table ([`Keys::grants`]) as zenoh's `access_control` configuration.
//!
//! Each grant becomes the zenoh messages it needs, on the flow where the hub (world-sim,
//! or a router) sees them: a robot's `put` arrives *ingress* on its link, the frame the
//! world sends it leaves *egress* on that link. Deny by default; a message no rule
//! allows is dropped by the hub.

use std::collections::BTreeMap;

use fluidswarm_protocol::{Grant, Keys, Role, Ros2Binding};
use serde_json::{json, Value};

/// The zenoh messages a grant allows, as (flow, message) pairs.
fn messages(grant: Grant) -> &'static [(&'static str, &'static str)] {
    match grant {
        Grant::Publish => &[("ingress", "put")],
        Grant::Subscribe => &[("ingress", "declare_subscriber"), ("egress", "put")],
        Grant::Query => &[("ingress", "query"), ("egress", "reply")],
        Grant::Serve => &[
            ("ingress", "declare_queryable"),
            ("ingress", "reply"),
            ("egress", "query"),
        ],
        Grant::Token => &[("ingress", "liveliness_token")],
        Grant::Watch => &[
            ("ingress", "declare_liveliness_subscriber"),
            ("ingress", "liveliness_query"),
            ("egress", "liveliness_token"),
        ],
        Grant::Browse => &[
            ("ingress", "declare_liveliness_subscriber"),
            ("ingress", "liveliness_query"),
        ],
    }
}

/// Declarations the hub forwards so that publishers and queriers know who listens.
/// They name keys, never carry data, and stay inside the run.
const METADATA: &[&str] = &["declare_subscriber", "declare_queryable"];

/// zenoh's `access_control` section for `roles` on the run of `keys`.
///
/// One subject per role (its user name), and per role one rule per flow and key set,
/// so a thousand robots give a few thousand rules, not one per message kind and key.
pub fn access_control(keys: &Keys, roles: &[Role]) -> Value {
    access_control_ros2(keys, roles, &BTreeMap::new())
}

/// [`access_control`] where the robots of `ros2` are field robots: each also gets
/// [`Keys::ros2_grants`] of its own ROS 2 base (its `cmd_vel`, `odom`, `pose`, `scan`
/// and its namespace's liveliness tokens).
pub fn access_control_ros2(
    keys: &Keys,
    roles: &[Role],
    ros2: &BTreeMap<u32, Ros2Binding>,
) -> Value {
    let mut rules = Vec::new();
    let mut subjects = Vec::new();
    let mut policies = Vec::new();
    for &role in roles {
        let user = role.user();
        let mut by_message: BTreeMap<(&str, &str), Vec<String>> = BTreeMap::new();
        let mut grants = keys.grants(role);
        let binding = match role {
            Role::Robot(id) => ros2.get(&id),
            _ => None,
        };
        if let Some(b) = binding {
            grants.extend(keys.ros2_grants(b));
        }
        for (grant, key) in grants {
            for &(flow, message) in messages(grant) {
                by_message
                    .entry((flow, message))
                    .or_default()
                    .push(key.clone());
            }
        }
        for message in METADATA {
            by_message
                .entry(("egress", message))
                .or_default()
                .push(format!("{}/**", keys.prefix()));
            // The ROS side's declarations on the robot's own topics, so its cmd_vel
            // publisher knows the base listens.
            if let Some(b) = binding {
                for (_, key) in keys.ros2_grants(b) {
                    if !key.starts_with("@ros2_lv") {
                        by_message.entry(("egress", message)).or_default().push(key);
                    }
                }
            }
        }
        // (flow, sorted keys) → messages: grants on the same keys share one rule.
        let mut per_rule: BTreeMap<(&str, Vec<String>), Vec<&str>> = BTreeMap::new();
        for ((flow, message), mut list) in by_message {
            list.sort();
            list.dedup();
            per_rule.entry((flow, list)).or_default().push(message);
        }
        let mut ids = Vec::new();
        for (i, ((flow, key_exprs), msgs)) in per_rule.into_iter().enumerate() {
            let id = format!("{user}/{i}");
            rules.push(json!({
                "id": id,
                "messages": msgs,
                "flows": [flow],
                "permission": "allow",
                "key_exprs": key_exprs,
            }));
            ids.push(id);
        }
        subjects.push(json!({ "id": user, "usernames": [user] }));
        policies.push(json!({ "id": user, "rules": ids, "subjects": [user] }));
    }
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rule_keys(acl: &Value, user: &str, flow: &str, message: &str) -> Vec<String> {
        let mut out = Vec::new();
        for r in acl["rules"].as_array().into_iter().flatten() {
            let id = r["id"].as_str().unwrap_or_default();
            let ours = id.split('/').next() == Some(user);
            let has = |field: &str, v: &str| {
                r[field]
                    .as_array()
                    .is_some_and(|a| a.iter().any(|x| x.as_str() == Some(v)))
            };
            if ours && has("flows", flow) && has("messages", message) {
                for k in r["key_exprs"].as_array().into_iter().flatten() {
                    out.push(k.as_str().unwrap_or_default().to_owned());
                }
            }
        }
        out.sort();
        out
    }

    #[test]
    fn a_robot_may_put_only_its_own_keys_and_receive_only_its_own_frames() {
        let k = Keys::new("r").expect("valid");
        let acl = access_control(&k, &[Role::World, Role::Robot(2), Role::Robot(3)]);
        assert_eq!(
            rule_keys(&acl, "robot-3", "ingress", "put"),
            vec![
                k.robot_applied(3),
                k.robot_field(3),
                k.robot_hello(3),
                k.robot_out(3)
            ]
        );
        let frames = rule_keys(&acl, "robot-3", "egress", "put");
        assert!(frames.contains(&k.robot_frame(3)), "{frames:?}");
        assert!(!frames.contains(&k.robot_frame(2)), "{frames:?}");
        assert_eq!(
            rule_keys(&acl, "robot-3", "ingress", "liveliness_token"),
            vec![k.robot_alive(3)]
        );
        assert!(rule_keys(&acl, "robot-3", "ingress", "declare_queryable").is_empty());
        assert_eq!(acl["default_permission"], "deny");
    }

    #[test]
    fn every_policy_names_existing_rules_and_subjects() {
        let k = Keys::new("r").expect("valid");
        let roles = [
            Role::World,
            Role::Ccl,
            Role::Robot(0),
            Role::Console,
            Role::Viewer,
        ];
        let acl = access_control(&k, &roles);
        let rule_ids: Vec<&str> = acl["rules"]
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(|r| r["id"].as_str())
            .collect();
        let mut unique = rule_ids.clone();
        unique.sort();
        unique.dedup();
        assert_eq!(unique.len(), rule_ids.len(), "rule ids are unique");
        for p in acl["policies"].as_array().into_iter().flatten() {
            for r in p["rules"].as_array().into_iter().flatten() {
                assert!(rule_ids.contains(&r.as_str().unwrap_or_default()), "{r}");
            }
        }
        assert_eq!(acl["subjects"].as_array().map(Vec::len), Some(roles.len()));
    }

    #[test]
    fn zenoh_accepts_the_generated_configuration() {
        let k = Keys::new("r").expect("valid");
        let acl = access_control(&k, &[Role::World, Role::Ccl, Role::Robot(0), Role::Viewer]);
        let mut config = zenoh::Config::default();
        config
            .insert_json5("access_control", &acl.to_string())
            .expect("zenoh takes the generated access_control section");
    }

    #[test]
    fn a_field_robot_may_put_only_its_own_cmd_vel() {
        let k = Keys::new("r").expect("valid");
        let mut ros2 = BTreeMap::new();
        ros2.insert(
            3,
            Ros2Binding {
                domain: 0,
                namespace: "/tb3_3".into(),
            },
        );
        let roles = [Role::World, Role::Robot(2), Role::Robot(3)];
        let acl = access_control_ros2(&k, &roles, &ros2);
        let puts = rule_keys(&acl, "robot-3", "ingress", "put");
        assert!(puts.contains(&"0/tb3_3/cmd_vel/**".to_owned()), "{puts:?}");
        assert!(puts.contains(&k.robot_field(3)), "{puts:?}");
        let reads = rule_keys(&acl, "robot-3", "egress", "put");
        assert!(reads.contains(&"0/tb3_3/odom/**".to_owned()), "{reads:?}");
        assert!(reads.contains(&k.all_field()), "{reads:?}");
        // Its graph: it may ask for the domain's tokens (as rmw_zenoh does), and is
        // handed those of its own namespace only.
        let asks = rule_keys(&acl, "robot-3", "ingress", "declare_liveliness_subscriber");
        assert!(asks.contains(&"@ros2_lv/0/**".to_owned()), "{asks:?}");
        let sees = rule_keys(&acl, "robot-3", "egress", "liveliness_token");
        assert!(
            sees.contains(&"@ros2_lv/0/*/*/*/*/*/%tb3_3/**".to_owned()),
            "{sees:?}"
        );
        assert!(
            sees.iter()
                .all(|k| !k.starts_with("@ros2_lv") || k.ends_with("%tb3_3/**")),
            "{sees:?}"
        );
        // Control: robot 2 has no binding, so no ROS 2 key at all.
        let puts2 = rule_keys(&acl, "robot-2", "ingress", "put");
        assert!(
            puts2.iter().all(|p| p.starts_with("fluidswarm/")),
            "{puts2:?}"
        );
        // zenoh takes it.
        let mut config = zenoh::Config::default();
        config
            .insert_json5("access_control", &acl.to_string())
            .expect("zenoh takes the generated access_control section");
    }
}
