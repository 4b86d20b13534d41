//! What a solve request may change of a session's solver options and tolerances, read the same
//! for both doors.

use crate::calib::robust::NoiseModel;
use crate::calib::{Method, SolveOptions};
use crate::store::model::Tolerances;
use serde::{Deserialize, Serialize};

/// What one solve changes of the session's solver options and tolerances: an absent field
/// keeps the session's value, `noise` replaces the session's noise model whole.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SolveOverrides {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub method: Option<Method>,
    /// RANSAC inlier threshold (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inlier_threshold_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise: Option<NoiseModel>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimate_range_bias: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub protocol_train: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub protocol_repeats: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Farthest fiducial range (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_range_m: Option<f64>,
    /// Estimate the radar's receiver gains and phases with the extrinsic.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibrate_array: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tolerances: Option<ToleranceOverrides>,
}

/// What one solve changes of the session's tolerances.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ToleranceOverrides {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_rmse_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_test_rmse_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_sigma_xy_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_sigma_yaw_rad: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_inliers: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_positions_lost: Option<usize>,
}

impl SolveOverrides {
    /// Reads overrides from a request's JSON (`null` is none), naming the field that is wrong:
    /// `tolerances.max_rmse_m: invalid type: string "a", expected f64`.
    pub fn from_json(v: serde_json::Value) -> Result<SolveOverrides, String> {
        match &v {
            serde_json::Value::Null => return Ok(SolveOverrides::default()),
            serde_json::Value::Object(_) => {}
            // serde reads a struct from an array too (fields by position): refused here.
            other => {
                let kind = match other {
                    serde_json::Value::Array(_) => "an array",
                    serde_json::Value::String(_) => "a string",
                    serde_json::Value::Number(_) => "a number",
                    _ => "a boolean",
                };
                return Err(format!(
                    "solve overrides must be a JSON object of option names, not {kind}"
                ));
            }
        }
        serde_path_to_error::deserialize(v).map_err(|e| {
            let path = e.path().to_string();
            if path == "." {
                e.into_inner().to_string()
            } else {
                format!("{path}: {}", e.into_inner())
            }
        })
    }

    /// The session's options and tolerances with these applied, each checked against its range.
    pub fn apply(
        &self,
        solver: &SolveOptions,
        tolerances: &Tolerances,
    ) -> Result<(SolveOptions, Tolerances), String> {
        fn set<T: Copy>(field: &mut T, over: Option<T>) {
            if let Some(v) = over {
                *field = v;
            }
        }
        let mut s = solver.clone();
        set(&mut s.method, self.method);
        set(&mut s.inlier_threshold_m, self.inlier_threshold_m);
        set(&mut s.noise, self.noise);
        set(&mut s.estimate_range_bias, self.estimate_range_bias);
        set(&mut s.protocol_train, self.protocol_train);
        set(&mut s.protocol_repeats, self.protocol_repeats);
        set(&mut s.seed, self.seed);
        set(&mut s.max_range_m, self.max_range_m);
        set(&mut s.calibrate_array, self.calibrate_array);
        let mut t = tolerances.clone();
        if let Some(o) = &self.tolerances {
            set(&mut t.max_rmse_m, o.max_rmse_m);
            set(&mut t.max_test_rmse_m, o.max_test_rmse_m);
            set(&mut t.max_sigma_xy_m, o.max_sigma_xy_m);
            set(&mut t.max_sigma_yaw_rad, o.max_sigma_yaw_rad);
            set(&mut t.min_inliers, o.min_inliers);
            set(&mut t.max_positions_lost, o.max_positions_lost);
        }
        s.validate()?;
        t.validate()?;
        Ok((s, t))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn overrides_that_are_no_object_are_refused_naming_what_they_are() {
        for (v, kind) in [
            (json!([0.2]), "an array"),
            (json!("ransac"), "a string"),
            (json!(3), "a number"),
            (json!(true), "a boolean"),
        ] {
            assert_eq!(
                SolveOverrides::from_json(v),
                Err(format!(
                    "solve overrides must be a JSON object of option names, not {kind}"
                ))
            );
        }
        assert_eq!(
            SolveOverrides::from_json(serde_json::Value::Null),
            Ok(SolveOverrides::default())
        );
    }

    #[test]
    fn a_wrong_option_is_named_by_its_path() {
        let e = SolveOverrides::from_json(json!({"tolerances": {"max_rmse_m": "a"}})).unwrap_err();
        assert!(
            e.starts_with("tolerances.max_rmse_m: invalid type: string \"a\", expected f64"),
            "{e}"
        );
        // A misspelt option is named, with the ones there are.
        let e = SolveOverrides::from_json(json!({"sede": 7})).unwrap_err();
        assert!(
            e.starts_with("sede: unknown field `sede`, expected one of `method`"),
            "{e}"
        );
    }

    #[test]
    fn overrides_replace_only_what_they_name_and_are_checked() {
        let (s0, t0) = (SolveOptions::default(), Tolerances::default());
        let o = SolveOverrides::from_json(json!({
            "inlier_threshold_m": 0.05,
            "seed": 7,
            "tolerances": {"min_inliers": 4}
        }))
        .unwrap();
        let (s, t) = o.apply(&s0, &t0).unwrap();
        assert_eq!(
            s,
            SolveOptions {
                inlier_threshold_m: 0.05,
                seed: 7,
                ..s0.clone()
            }
        );
        assert_eq!(
            t,
            Tolerances {
                min_inliers: 4,
                ..t0.clone()
            }
        );
        let bad = SolveOverrides {
            inlier_threshold_m: Some(-1.0),
            ..SolveOverrides::default()
        };
        let e = bad.apply(&s0, &t0).unwrap_err();
        assert!(e.contains("inlier_threshold_m"), "{e}");
    }
}
