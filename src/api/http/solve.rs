//! Solves: the session's solver options overlaid with the request's, judged by tolerances.

use super::correspondences::correspondences;
use super::error::ApiError;
use super::error::ErrorBody;
use super::{AppState, Loaded, json_body, run_dsp};
use crate::calib::{self, Pair, SolveOptions};
use crate::session::model::{SolutionRecord, Tolerances, Verdict};
use axum::Json;
use axum::extract::State;
use axum::extract::rejection::JsonRejection;
use serde::Serialize;

/// Overlays a request's JSON object on stored defaults, so a solve names only what it changes.
fn overlay<T: Serialize + serde::de::DeserializeOwned>(
    base: &T,
    over: Option<serde_json::Value>,
    what: &str,
) -> Result<T, ApiError> {
    let mut v = serde_json::to_value(base).map_err(|e| ApiError::internal(e.to_string()))?;
    match over {
        Some(serde_json::Value::Object(m)) => {
            for (k, x) in m {
                v[k] = x;
            }
        }
        None | Some(serde_json::Value::Null) => {}
        Some(_) => {
            return Err(ApiError::unprocessable(
                "invalid_body",
                format!("{what} must be a JSON object"),
            ));
        }
    }
    serde_json::from_value(v)
        .map_err(|e| ApiError::unprocessable("invalid_body", format!("{what}: {e}")))
}

/// The request: any of the solver options (overriding the session's for this solve) and
/// optionally `tolerances` (likewise).
#[derive(Debug, Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct SolveRequest {
    #[serde(flatten)]
    pub options: Option<SolveOptions>,
    pub tolerances: Option<Tolerances>,
}

/// A stored solution as the API answers it.
#[derive(Debug, Clone, Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct SolutionResponse {
    #[serde(flatten)]
    pub solution: calib::Solution,
    /// The positions (correspondence numbers) the solve used, in pair order.
    pub positions: Vec<i64>,
    pub verdict: Verdict,
    pub tolerances: Tolerances,
    pub solution_id: i64,
    /// Unix time (s).
    pub created_at_s: f64,
}

impl SolutionResponse {
    pub fn from_record(r: &SolutionRecord) -> Result<SolutionResponse, ApiError> {
        let mut v = r.solution.clone();
        v["solution_id"] = serde_json::json!(r.id);
        v["created_at_s"] = serde_json::json!(r.created_at_s);
        serde_json::from_value(v)
            .map_err(|e| ApiError::internal(format!("stored solution {} is unreadable: {e}", r.id)))
    }
}

#[utoipa::path(
    post,
    path = "/v1/sessions/{id}/solve",
    tag = "solve",
    params(("id" = String, Path, description = "Session id")),
    request_body(content = SolveRequest, description = "Overrides of the session's solver options and tolerances; `{}` solves with the session's"),
    responses(
        (status = 200, description = "The solution, stored; GET …/extrinsics returns it until the next solve", body = SolutionResponse),
        (status = 400, description = "Malformed JSON", body = ErrorBody),
        (status = 404, description = "Unknown session", body = ErrorBody),
        (status = 415, description = "Not application/json", body = ErrorBody),
        (status = 422, description = "Invalid options (`invalid_body`) or too few / degenerate usable pairs (`degenerate_pairs`)", body = ErrorBody),
    ),
    security((), ("station_token" = [])),
)]
pub async fn solve(
    State(s): State<AppState>,
    Loaded(session): Loaded,
    body: Result<Json<serde_json::Value>, JsonRejection>,
) -> Result<Json<SolutionResponse>, ApiError> {
    let mut overlay_body = match json_body(body)? {
        serde_json::Value::Object(m) => m,
        serde_json::Value::Null => Default::default(),
        _ => {
            return Err(ApiError::unprocessable(
                "invalid_body",
                "solve options must be a JSON object",
            ));
        }
    };
    let tolerances = overlay_body.remove("tolerances");
    let opts: SolveOptions = overlay(
        &session.config.solver,
        Some(serde_json::Value::Object(overlay_body)),
        "solve options",
    )?;
    let tolerances: Tolerances = overlay(&session.config.tolerances, tolerances, "tolerances")?;
    tolerances
        .validate()
        .map_err(|e| ApiError::unprocessable("invalid_body", e))?;
    let corr = correspondences(s.store.as_ref(), &session).await?;
    let (positions, pairs): (Vec<i64>, Vec<Pair>) = corr
        .iter()
        .filter_map(|c| {
            c.usable()
                .map(|(radar, lidar)| (c.position, Pair { radar, lidar }))
        })
        .unzip();
    let usable = positions.len();
    let solution = run_dsp(&s, move || calib::solve(&pairs, &opts))
        .await?
        .map_err(|e| {
            ApiError::unprocessable("degenerate_pairs", e.to_string()).with_detail(
                serde_json::json!({"usable_positions": usable, "positions": corr.len()}),
            )
        })?;
    let verdict = tolerances.judge(&solution);
    let stored = StoredSolution {
        solution,
        positions,
        verdict,
        tolerances,
    };
    let value = serde_json::to_value(&stored).map_err(|e| ApiError::internal(e.to_string()))?;
    let record = s.store.add_solution(&session.id, value).await?;
    Ok(Json(SolutionResponse::from_record(&record)?))
}

/// What is stored of a solve (the id and time come from the store).
#[derive(Serialize)]
struct StoredSolution {
    #[serde(flatten)]
    solution: calib::Solution,
    positions: Vec<i64>,
    verdict: Verdict,
    tolerances: Tolerances,
}
