//! The OpenAPI 3.1 document, generated from the handlers' and wire types' annotations.
//!
//! `api/openapi.yaml` is this document as checked in; `tests/openapi.rs` fails when the two
//! differ, and `CALTAG_UPDATE_OPENAPI=1 cargo test --test openapi` rewrites the file.

use super::Status;
use super::correspondences::{self, PatchCorrespondence};
use super::error::{ErrorBody, ErrorInfo};
use super::extrinsics;
use super::sessions::{self, CreateSession, SessionPage};
use super::solve::{self, SolutionView};
use super::uploads;
use crate::session::pairing::{Correspondence, SideAggregate};
use crate::store::model::{DetectionDetail, DetectionRecord, FrameMeta, Sensor, Session};
use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};
use utoipa::{Modify, OpenApi};

#[derive(OpenApi)]
#[openapi(
    info(
        title = "CalTag calibration service",
        description = "Radar–LiDAR extrinsic calibration with mmWave backscatter tags. Stations create a session per vehicle, upload radar frames and LiDAR scans while an operator moves the tag, and solve for the extrinsic. Every error answers `{\"error\": {\"code\", \"message\", \"detail\"?}}`. With station tokens configured, every `/v1` route needs `Authorization: Bearer <token>` and a station sees only its own sessions. Units are SI (metres, seconds, radians).",
        license(name = "Apache-2.0", identifier = "Apache-2.0"),
    ),
    paths(
        super::healthz,
        super::readyz,
        super::metrics,
        sessions::create_session,
        sessions::list_sessions,
        sessions::get_session,
        sessions::delete_session,
        uploads::upload_radar,
        uploads::upload_lidar,
        uploads::list_detections,
        correspondences::list_correspondences,
        correspondences::patch_correspondence,
        correspondences::drop_correspondence,
        solve::solve,
        extrinsics::get_extrinsics,
        extrinsics::get_yaml,
        extrinsics::get_urdf,
        extrinsics::get_tf,
        extrinsics::get_tf_params,
        extrinsics::get_autoware,
        super::live::events,
        super::live::region_map,
        super::live::coverage,
    ),
    components(schemas(
        Status,
        ErrorBody,
        ErrorInfo,
        CreateSession,
        Session,
        SessionPage,
        Sensor,
        FrameMeta,
        DetectionRecord,
        DetectionDetail,
        Correspondence,
        SideAggregate,
        PatchCorrespondence,
        crate::session::solve::SolveOverrides,
        crate::session::solve::ToleranceOverrides,
        SolutionView,
        crate::session::export::Extrinsics,
        crate::session::export::Transform,
        crate::store::model::ExportConfig,
        crate::session::events::SessionEvent,
        super::live::StreamEvent,
        crate::session::events::EventKind,
        crate::radar::tag::RegionMap,
        crate::radar::tag::SearchOutline,
        crate::radar::tag::MapMark,
        super::live::Coverage,
        crate::calib::evaluate::Sector,
    )),
    modifiers(&StationToken, &Oas31Shapes, &FlatOutcomes),
    tags(
        (name = "sessions", description = "A calibration session per vehicle"),
        (name = "uploads", description = "Radar frames and LiDAR scans"),
        (name = "correspondences", description = "Radar/LiDAR pairs by position"),
        (name = "solve", description = "Extrinsic solutions and their exports"),
        (name = "live", description = "What the station dashboard (`/ui`) watches: change events, region maps, coverage"),
        (name = "operations", description = "Health, readiness, metrics"),
    ),
)]
pub struct ApiDoc;

struct StationToken;

impl Modify for StationToken {
    fn modify(&self, doc: &mut utoipa::openapi::OpenApi) {
        let components = doc.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "station_token",
            SecurityScheme::Http(
                HttpBuilder::new()
                    .scheme(HttpAuthScheme::Bearer)
                    .description(Some(
                        "A station's token from the service config ([tokens] station = \"…\")",
                    ))
                    .build(),
            ),
        );
    }
}

/// Shapes the generator writes in OAS 3.0 form or that no header can take: an optional header
/// is a plain string (not `[string, null]`: a header is absent, never null), and a binary
/// request body is a string with its `contentMediaType` (3.1) instead of `format: binary`.
struct Oas31Shapes;

impl Modify for Oas31Shapes {
    fn modify(&self, doc: &mut utoipa::openapi::OpenApi) {
        use utoipa::openapi::path::ParameterIn;
        use utoipa::openapi::{ObjectBuilder, RefOr, Type};
        let binary = serde_json::json!({"type": "string", "format": "binary"});
        for item in doc.paths.paths.values_mut() {
            let ops = [
                &mut item.get,
                &mut item.put,
                &mut item.post,
                &mut item.delete,
                &mut item.options,
                &mut item.head,
                &mut item.patch,
                &mut item.trace,
            ];
            for op in ops.into_iter().flatten() {
                for p in op.parameters.iter_mut().flatten() {
                    if let RefOr::T(p) = p
                        && p.parameter_in == ParameterIn::Header
                    {
                        p.schema = Some(ObjectBuilder::new().schema_type(Type::String).into());
                    }
                }
                if let Some(RefOr::T(body)) = &mut op.request_body {
                    for (media, content) in body.content.iter_mut() {
                        if let RefOr::T(content) = content
                            && content.schema.as_ref().is_some_and(|s| match s {
                                RefOr::Ref(r) => r.ref_location == "#/components/schemas/Binary",
                                s => serde_json::to_value(s).ok() == Some(binary.clone()),
                            })
                        {
                            content.schema = Some(
                                ObjectBuilder::new()
                                    .schema_type(Type::String)
                                    .content_media_type(media.clone())
                                    .into(),
                            );
                        }
                    }
                }
            }
        }
        if let Some(c) = doc.components.as_mut() {
            c.schemas.remove("Binary");
        }
    }
}

impl ApiDoc {
    pub fn openapi_doc() -> utoipa::openapi::OpenApi {
        let mut doc = <ApiDoc as OpenApi>::openapi();
        doc.info.version = env!("CARGO_PKG_VERSION").to_string();
        doc
    }
}

/// utoipa writes an internally tagged enum as a `oneOf` of `allOf`s (the variant's schema and
/// an object with the tag), which client generators drop (openapi-python-client 0.29 drops
/// the detection outcomes, and every operation returning a detection with them). Each outcome
/// becomes a `oneOf` of plain objects instead: the variant's properties with `status` inline,
/// a not-found variant once per `reason`, each named (`TagFound`, `TagNotFoundMusicFailed`, …).
struct FlatOutcomes;

impl Modify for FlatOutcomes {
    fn modify(&self, doc: &mut utoipa::openapi::OpenApi) {
        use utoipa::openapi::{Ref, RefOr, Schema};
        let Some(components) = doc.components.as_mut() else {
            return;
        };
        let schemas = &mut components.schemas;
        for (outcome, prefix) in [("TagOutcome", "Tag"), ("LidarOutcome", "Lidar")] {
            let Some(RefOr::T(Schema::OneOf(one))) = schemas.get(outcome).cloned() else {
                continue;
            };
            let mut items = Vec::new();
            for member in one.items {
                let RefOr::T(Schema::AllOf(all)) = &member else {
                    items.push(member);
                    continue;
                };
                let (Some(RefOr::Ref(target)), Some(RefOr::T(Schema::Object(tag)))) =
                    (all.items.first(), all.items.get(1))
                else {
                    items.push(member);
                    continue;
                };
                let (Some(status), Some(status_name)) = (
                    tag.properties.get("status").cloned(),
                    tag.properties.get("status").and_then(first_enum),
                ) else {
                    items.push(member);
                    continue;
                };
                let name = target.ref_location.rsplit('/').next().unwrap_or_default();
                let variants = match schemas.get(name) {
                    Some(RefOr::T(Schema::OneOf(v))) => v.items.clone(),
                    Some(other) => vec![other.clone()],
                    None => Vec::new(),
                };
                for v in variants {
                    let RefOr::T(Schema::Object(mut obj)) = v else {
                        continue;
                    };
                    obj.properties.insert("status".into(), status.clone());
                    obj.required.push("status".into());
                    let variant = match obj.properties.get("reason").and_then(first_enum) {
                        Some(reason) => format!("{prefix}NotFound{}", camel(&reason)),
                        None => format!("{prefix}{}", camel(&status_name)),
                    };
                    items.push(RefOr::Ref(Ref::from_schema_name(variant.clone())));
                    schemas.insert(variant, RefOr::T(Schema::Object(obj)));
                }
            }
            let mut flat = utoipa::openapi::schema::OneOf::new();
            flat.items = items;
            flat.description = one.description;
            schemas.insert(outcome.into(), RefOr::T(Schema::OneOf(flat)));
        }
    }
}

/// The one value a single-value `enum` property allows (a serde tag).
fn first_enum(p: &utoipa::openapi::RefOr<utoipa::openapi::Schema>) -> Option<String> {
    match p {
        utoipa::openapi::RefOr::T(utoipa::openapi::Schema::Object(o)) => {
            o.enum_values.as_ref()?.first()?.as_str().map(String::from)
        }
        _ => None,
    }
}

fn camel(snake: &str) -> String {
    snake
        .split('_')
        .map(|w| {
            let mut c = w.chars();
            c.next()
                .map(|f| f.to_ascii_uppercase().to_string() + c.as_str())
                .unwrap_or_default()
        })
        .collect()
}

/// The document as YAML, as `api/openapi.yaml` holds it.
pub fn yaml() -> String {
    ApiDoc::openapi_doc()
        .to_yaml()
        .expect("the generated document serialises")
}
