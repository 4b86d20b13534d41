openapi: 3.1.0
info:
  title: CalTag calibration service
  description: 'Radar–LiDAR extrinsic calibration with mmWave backscatter tags. Stations create a session per vehicle, upload radar frames and LiDAR scans while an operator moves the tag, and solve for the extrinsic. Every error answers `{"error": {"code", "message", "detail"?}}`. With station tokens configured, every `/v1` route needs `Authorization: Bearer <token>` and a station sees only its own sessions. Units are SI (metres, seconds, radians).'
  license:
    name: Apache-2.0
    identifier: Apache-2.0
  version: 0.1.0
paths:
  /healthz:
    get:
      tags:
      - operations
      operationId: healthz
      responses:
        '200':
          description: The process is up
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Status'
  /metrics:
    get:
      tags:
      - operations
      operationId: metrics
      responses:
        '200':
          description: 'Prometheus text exposition: requests, latencies, detections by outcome, DSP queue depth, store errors'
          content:
            text/plain:
              schema:
                type: string
  /readyz:
    get:
      tags:
      - operations
      operationId: readyz
      responses:
        '200':
          description: The store answers
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Status'
        '503':
          description: The store does not answer
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /v1/sessions:
    get:
      tags:
      - sessions
      operationId: list_sessions
      parameters:
      - name: station
        in: query
        description: Only this station's sessions (with tokens on, always the caller's).
        required: false
        schema:
          type: string
      - name: after
        in: query
        description: The `next` cursor of the previous page.
        required: false
        schema:
          type: string
      - name: limit
        in: query
        description: Page size, 1–1000 (default 100).
        required: false
        schema:
          type: integer
          maximum: 1000
          minimum: 1
      responses:
        '200':
          description: One page of sessions
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/SessionPage'
        '400':
          description: Malformed query
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '401':
          description: Missing or unknown token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '403':
          description: Asked for another station's sessions
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - {}
      - station_token: []
    post:
      tags:
      - sessions
      operationId: create_session
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/CreateSession'
            example:
              radar:
                antenna_spacing_wavelengths: 0.5
                bandwidth_hz: 250000000.0
                carrier_hz: 24000000000.0
                chirp_interval_s: 0.00052
                chirps_per_frame: 128
                processing:
                  angle_snapshot_groups: 4
                  detection_threshold_db: 10.0
                  doppler_fft_size: 1024
                  doppler_side: expected
                  doppler_window: hann
                  lower_harmonic_max_drop_db: 12.0
                  max_oscillator_offset_ppm: 2000.0
                  max_radial_speed_mps: 0.0
                  music_angle_grid_rad: 0.004363323129985824
                  music_range_grid_m: 0.02
                  off_grid_refinement: true
                  range_fft_size: 1024
                  range_window: hann
                  refine_window: rectangular
                  require_lower_harmonic: false
                  subarray_len: null
                rx_antennas: 8
                sample_rate_hz: 2000000.0
                samples_per_chirp: 992
                sampling: real
                tag:
                  max_range_m: 15.0
                  min_doppler_hz: 60.0
                  modulation_hz: 500200.0
                  range_margin_m: 1.0
              station: eol-1
              vehicle: WVW00000000000042
        required: true
      responses:
        '201':
          description: The session, stored
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Session'
          links:
            DeleteSession:
              operationId: delete_session
              parameters:
                id: $response.body#/id
            GetExtrinsics:
              operationId: get_extrinsics
              parameters:
                id: $response.body#/id
            GetSession:
              operationId: get_session
              parameters:
                id: $response.body#/id
            ListCorrespondences:
              operationId: list_correspondences
              parameters:
                id: $response.body#/id
            ListDetections:
              operationId: list_detections
              parameters:
                id: $response.body#/id
            Solve:
              operationId: solve
              parameters:
                id: $response.body#/id
            UploadLidar:
              operationId: upload_lidar
              parameters:
                id: $response.body#/id
            UploadRadar:
              operationId: upload_radar
              parameters:
                id: $response.body#/id
        '400':
          description: Malformed JSON
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '401':
          description: Tokens are on and none (or an unknown one) was sent
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '403':
          description: The token belongs to another station
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: The chosen `id` is taken
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: Body over the limit
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          description: Not application/json
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: Invalid configuration (`invalid_config`) or body (`invalid_body`)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - {}
      - station_token: []
  /v1/sessions/{id}:
    get:
      tags:
      - sessions
      operationId: get_session
      parameters:
      - name: id
        in: path
        description: Session id
        required: true
        schema:
          type: string
      responses:
        '200':
          description: The session
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Session'
        '401':
          description: Missing or unknown token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '403':
          description: Another station's session
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: Unknown session
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - {}
      - station_token: []
    delete:
      tags:
      - sessions
      operationId: delete_session
      parameters:
      - name: id
        in: path
        description: Session id
        required: true
        schema:
          type: string
      responses:
        '204':
          description: Deleted with everything recorded in it
        '401':
          description: Missing or unknown token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '403':
          description: Another station's session
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: Unknown session
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - {}
      - station_token: []
  /v1/sessions/{id}/correspondences:
    get:
      tags:
      - correspondences
      operationId: list_correspondences
      parameters:
      - name: id
        in: path
        description: Session id
        required: true
        schema:
          type: string
      responses:
        '200':
          description: Explicit positions in order, then automatic ones in time order
          content:
            application/json:
              schema:
                type: array
                items:
                  $ref: '#/components/schemas/Correspondence'
        '401':
          description: Missing or unknown token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '403':
          description: Another station's session
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: Unknown session
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - {}
      - station_token: []
  /v1/sessions/{id}/correspondences/{k}:
    delete:
      tags:
      - correspondences
      operationId: drop_correspondence
      parameters:
      - name: id
        in: path
        description: Session id
        required: true
        schema:
          type: string
      - name: k
        in: path
        description: Position
        required: true
        schema:
          type: integer
          format: int64
      - name: tag
        in: query
        description: The tag's index in the radar config; 0 (the only one with one tag) when absent.
        required: false
        schema:
          type: integer
          maximum: 5
          minimum: 0
      responses:
        '204':
          description: 'Dropped: its detections no longer form a correspondence'
        '400':
          description: Malformed position or tag
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '401':
          description: Missing or unknown token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '403':
          description: Another station's session
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: Unknown session, or no correspondence of that tag at the position
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - {}
      - station_token: []
    patch:
      tags:
      - correspondences
      operationId: patch_correspondence
      parameters:
      - name: id
        in: path
        description: Session id
        required: true
        schema:
          type: string
      - name: k
        in: path
        description: Position
        required: true
        schema:
          type: integer
          format: int64
      - name: tag
        in: query
        description: The tag's index in the radar config; 0 (the only one with one tag) when absent.
        required: false
        schema:
          type: integer
          maximum: 5
          minimum: 0
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/PatchCorrespondence'
        required: true
      responses:
        '200':
          description: The correspondence as it now is
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Correspondence'
        '400':
          description: Malformed JSON, position or tag
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '401':
          description: Missing or unknown token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '403':
          description: Another station's session
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: Unknown session, or no correspondence of that tag at the position
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          description: Not application/json
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: 'Body is not {"excluded": bool}'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - {}
      - station_token: []
  /v1/sessions/{id}/coverage:
    get:
      tags:
      - live
      operationId: coverage
      parameters:
      - name: id
        in: path
        description: Session id
        required: true
        schema:
          type: string
      responses:
        '200':
          description: Correspondences per sector and where to place the tag next (radar frame)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Coverage'
        '401':
          description: Missing or unknown token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '403':
          description: Another station's session
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: Unknown session
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - {}
      - station_token: []
  /v1/sessions/{id}/detections:
    get:
      tags:
      - uploads
      operationId: list_detections
      parameters:
      - name: id
        in: path
        description: Session id
        required: true
        schema:
          type: string
      - name: sensor
        in: query
        description: 'Only this sensor''s detections: radar or lidar.'
        required: false
        schema:
          type: string
      responses:
        '200':
          description: Every recorded detection, found or not, in the order stored
          content:
            application/json:
              schema:
                type: array
                items:
                  $ref: '#/components/schemas/DetectionRecord'
        '400':
          description: Malformed query
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '401':
          description: Missing or unknown token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '403':
          description: Another station's session
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: Unknown session
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - {}
      - station_token: []
  /v1/sessions/{id}/detections/{n}/map:
    get:
      tags:
      - live
      description: 'The range–Doppler region a radar detection was searched in, pooled to at most 64 × 64 cells (JSON under 64 KB), with the search outline and the harmonics found: what the dashboard draws.'
      operationId: region_map
      parameters:
      - name: id
        in: path
        description: Session id
        required: true
        schema:
          type: string
      - name: n
        in: path
        description: The radar detection's id
        required: true
        schema:
          type: integer
          format: int64
      - name: tag
        in: query
        description: The tag's index in the radar config; 0 (the only one with one tag) when absent.
        required: false
        schema:
          type: integer
          maximum: 5
          minimum: 0
      responses:
        '200':
          description: The tag's map
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/RegionMap'
        '400':
          description: Malformed path or query
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '401':
          description: Missing or unknown token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '403':
          description: Another station's session
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: Unknown session, no such detection, or one without a map (a LiDAR scan, a lost sample, a tag the config does not have)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - {}
      - station_token: []
  /v1/sessions/{id}/events:
    get:
      tags:
      - live
      description: 'Server-sent events (`text/event-stream`), one per change of the session once it is durable: `detection` (a frame or scan stored, found or not; `detection_id`, `sensor`), `correspondence` (one excluded, re-included or dropped), `solution` (a solve stored). Each event''s data is a `SessionEvent` whose `kind` is the event''s name; fetch what changed through the other routes. The first event, `ready`, says the subscription is in place. `resync` means notices were missed (the client fell behind): reload everything. Only this replica''s changes are sent. The stream ends when the service stops.'
      operationId: events
      parameters:
      - name: id
        in: path
        description: Session id
        required: true
        schema:
          type: string
      responses:
        '200':
          description: The event stream
          content:
            text/event-stream:
              schema:
                $ref: '#/components/schemas/StreamEvent'
        '401':
          description: Missing or unknown token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '403':
          description: Another station's session
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: Unknown session
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: '`unavailable`: too many open streams'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - {}
      - station_token: []
  /v1/sessions/{id}/extrinsics:
    get:
      tags:
      - solve
      operationId: get_extrinsics
      parameters:
      - name: id
        in: path
        description: Session id
        required: true
        schema:
          type: string
      - name: parent
        in: query
        description: The parent (LiDAR) frame id; the session's `export.parent_frame` when absent.
        required: false
        schema:
          type: string
      - name: child
        in: query
        description: The child (radar) frame id; the session's `export.child_frame` when absent.
        required: false
        schema:
          type: string
      - name: format
        in: query
        description: Only `json` here; the other forms have a path each (`…/extrinsics/urdf`, …).
        required: false
        schema:
          type: string
      responses:
        '200':
          description: 'The latest solution and its transform; header `caltag-verdict: pass|fail`'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Extrinsics'
        '400':
          description: A frame name tf2 would refuse, or a `format` other than json (each text form has its own path)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: Unknown session, or no solution yet
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - {}
      - station_token: []
  /v1/sessions/{id}/extrinsics/autoware:
    get:
      tags:
      - solve
      operationId: get_autoware
      parameters:
      - name: id
        in: path
        description: Session id
        required: true
        schema:
          type: string
      - name: parent
        in: query
        description: The parent (LiDAR) frame id; the session's `export.parent_frame` when absent.
        required: false
        schema:
          type: string
      - name: child
        in: query
        description: The child (radar) frame id; the session's `export.child_frame` when absent.
        required: false
        schema:
          type: string
      - name: format
        in: query
        description: Only `json` here; the other forms have a path each (`…/extrinsics/urdf`, …).
        required: false
        schema:
          type: string
      responses:
        '200':
          description: 'Autoware''s sensor_kit_calibration.yaml: parent → child → x, y, z, roll, pitch, yaw'
          content:
            application/yaml:
              schema:
                type: string
        '400':
          description: A frame name tf2 would refuse
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: Unknown session, or no solution yet
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - {}
      - station_token: []
  /v1/sessions/{id}/extrinsics/tf:
    get:
      tags:
      - solve
      operationId: get_tf
      parameters:
      - name: id
        in: path
        description: Session id
        required: true
        schema:
          type: string
      - name: parent
        in: query
        description: The parent (LiDAR) frame id; the session's `export.parent_frame` when absent.
        required: false
        schema:
          type: string
      - name: child
        in: query
        description: The child (radar) frame id; the session's `export.child_frame` when absent.
        required: false
        schema:
          type: string
      - name: format
        in: query
        description: Only `json` here; the other forms have a path each (`…/extrinsics/urdf`, …).
        required: false
        schema:
          type: string
      responses:
        '200':
          description: '`ros2 run tf2_ros static_transform_publisher --x … --qw … --frame-id … --child-frame-id …`'
          content:
            text/plain:
              schema:
                type: string
        '400':
          description: A frame name tf2 would refuse
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: Unknown session, or no solution yet
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - {}
      - station_token: []
  /v1/sessions/{id}/extrinsics/tf-params:
    get:
      tags:
      - solve
      operationId: get_tf_params
      parameters:
      - name: id
        in: path
        description: Session id
        required: true
        schema:
          type: string
      - name: parent
        in: query
        description: The parent (LiDAR) frame id; the session's `export.parent_frame` when absent.
        required: false
        schema:
          type: string
      - name: child
        in: query
        description: The child (radar) frame id; the session's `export.child_frame` when absent.
        required: false
        schema:
          type: string
      - name: format
        in: query
        description: Only `json` here; the other forms have a path each (`…/extrinsics/urdf`, …).
        required: false
        schema:
          type: string
      responses:
        '200':
          description: A ROS 2 parameters file for static_transform_publisher (translation.*, rotation.*)
          content:
            application/yaml:
              schema:
                type: string
        '400':
          description: A frame name tf2 would refuse
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: Unknown session, or no solution yet
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - {}
      - station_token: []
  /v1/sessions/{id}/extrinsics/urdf:
    get:
      tags:
      - solve
      operationId: get_urdf
      parameters:
      - name: id
        in: path
        description: Session id
        required: true
        schema:
          type: string
      - name: parent
        in: query
        description: The parent (LiDAR) frame id; the session's `export.parent_frame` when absent.
        required: false
        schema:
          type: string
      - name: child
        in: query
        description: The child (radar) frame id; the session's `export.child_frame` when absent.
        required: false
        schema:
          type: string
      - name: format
        in: query
        description: Only `json` here; the other forms have a path each (`…/extrinsics/urdf`, …).
        required: false
        schema:
          type: string
      responses:
        '200':
          description: 'A URDF robot: the parent and child links and the fixed joint between them'
          content:
            application/xml:
              schema:
                type: string
        '400':
          description: A frame name tf2 would refuse
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: Unknown session, or no solution yet
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - {}
      - station_token: []
  /v1/sessions/{id}/extrinsics/yaml:
    get:
      tags:
      - solve
      operationId: get_yaml
      parameters:
      - name: id
        in: path
        description: Session id
        required: true
        schema:
          type: string
      - name: parent
        in: query
        description: The parent (LiDAR) frame id; the session's `export.parent_frame` when absent.
        required: false
        schema:
          type: string
      - name: child
        in: query
        description: The child (radar) frame id; the session's `export.child_frame` when absent.
        required: false
        schema:
          type: string
      - name: format
        in: query
        description: Only `json` here; the other forms have a path each (`…/extrinsics/urdf`, …).
        required: false
        schema:
          type: string
      responses:
        '200':
          description: 'The latest solution as YAML: verdict, frames, translation, rotation (rpy and quaternion)'
          content:
            application/yaml:
              schema:
                type: string
        '400':
          description: A frame name tf2 would refuse
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: Unknown session, or no solution yet
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - {}
      - station_token: []
  /v1/sessions/{id}/lidar:
    post:
      tags:
      - uploads
      description: 'The scan is detected merged with the session''s earlier scans of its dwell: those of the same `position`, or, without one, those taken within `pairing.lidar_merge_window_s`; at most `pairing.lidar_merge_scans` scans. The detection''s `scans` says how many merged.'
      operationId: upload_lidar
      parameters:
      - name: id
        in: path
        description: Session id
        required: true
        schema:
          type: string
      - name: position
        in: query
        description: The position this frame belongs to; without it the session pairs by stillness.
        required: false
        schema:
          type: integer
          format: int64
      - name: timestamp
        in: query
        description: Capture time (s) on a clock shared by both sensors; without it, the receive time.
        required: false
        schema:
          type: number
          format: double
      - name: dtype
        in: query
        description: |-
          Sample type of an `application/octet-stream` body: int16 (default for real sampling),
          float32, float64, complex64 (default for complex sampling).
        required: false
        schema:
          type: string
      - name: Idempotency-Key
        in: header
        description: A client retry with the same key stores nothing new and answers with the first record
        required: false
        schema:
          type: string
      requestBody:
        description: 'One LiDAR scan: N×3 or N×4 .npy, PCD (ascii, binary, binary_compressed), or a ROS 2 sensor_msgs/msg/PointCloud2 in CDR (as rmw_zenoh publishes it); at most max_body_bytes / 12 points, and a compressed PCD expands to at most max_body_bytes'
        content:
          application/octet-stream:
            schema:
              type: string
              contentMediaType: application/octet-stream
          application/x-npy:
            schema:
              type: string
              contentMediaType: application/x-npy
          application/x-pcd:
            schema:
              type: string
              contentMediaType: application/x-pcd
          application/x-ros2-pointcloud2-cdr:
            schema:
              type: string
              contentMediaType: application/x-ros2-pointcloud2-cdr
        required: true
      responses:
        '200':
          description: 'The fiducial was found (several tags: `detail.boards` holds every board); the detection is stored'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/DetectionRecord'
        '400':
          description: Malformed query or header
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '401':
          description: Missing or unknown token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '403':
          description: Another station's session
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: Unknown session
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '408':
          description: '`request_timeout`: the body stalled or took too long'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: The Idempotency-Key was used for a different upload
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: Body over the limit
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          description: Unsupported media type
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: '`fiducial_not_found` (stored; `detail` is the record), or an unusable scan: `invalid_scan`'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - {}
      - station_token: []
  /v1/sessions/{id}/radar:
    post:
      tags:
      - uploads
      operationId: upload_radar
      parameters:
      - name: id
        in: path
        description: Session id
        required: true
        schema:
          type: string
      - name: position
        in: query
        description: The position this frame belongs to; without it the session pairs by stillness.
        required: false
        schema:
          type: integer
          format: int64
      - name: timestamp
        in: query
        description: Capture time (s) on a clock shared by both sensors; without it, the receive time.
        required: false
        schema:
          type: number
          format: double
      - name: dtype
        in: query
        description: |-
          Sample type of an `application/octet-stream` body: int16 (default for real sampling),
          float32, float64, complex64 (default for complex sampling).
        required: false
        schema:
          type: string
      - name: Idempotency-Key
        in: header
        description: A client retry with the same key stores nothing new and answers with the first record
        required: false
        schema:
          type: string
      requestBody:
        description: One radar frame, rx × chirps × samples
        content:
          application/octet-stream:
            schema:
              type: string
              contentMediaType: application/octet-stream
          application/x-npy:
            schema:
              type: string
              contentMediaType: application/x-npy
        required: true
      responses:
        '200':
          description: 'The tag was found (several tags: at least one; `detail.tags` holds each tag''s outcome); the detection is stored'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/DetectionRecord'
        '400':
          description: Malformed query or header
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '401':
          description: Missing or unknown token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '403':
          description: Another station's session
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: Unknown session
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '408':
          description: '`request_timeout`: the body stalled or took too long'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: The Idempotency-Key was used for a different upload
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: Body over the limit
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          description: Unsupported media type
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: '`fiducial_not_found` (stored; `detail` is the record), or an unusable frame: `invalid_frame`, `shape_mismatch`, `unsupported_dtype`'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - {}
      - station_token: []
  /v1/sessions/{id}/solve:
    post:
      tags:
      - solve
      operationId: solve
      parameters:
      - name: id
        in: path
        description: Session id
        required: true
        schema:
          type: string
      requestBody:
        description: Overrides of the session's solver options and tolerances; `{}` solves with the session's
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/SolveOverrides'
        required: true
      responses:
        '200':
          description: The solution, stored; GET …/extrinsics returns it until the next solve
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/SolutionView'
        '400':
          description: Malformed JSON
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: Unknown session
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          description: Not application/json
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: An override of the wrong type, unknown or out of its range, named in the message (`invalid_body`), or too few / degenerate usable pairs (`degenerate_pairs`)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - {}
      - station_token: []
components:
  schemas:
    ArrayCalibration:
      type: object
      description: What array self-calibration found and chose.
      required:
      - chosen
      - rx_calibration
      - rx_calibration_sigma
      - nonlinear
      - rms_yaw_error_nonlinear_rad
      - expected_linear_bias_rad
      - azimuth_min_rad
      - azimuth_max_rad
      - azimuths_rad
      - warnings
      properties:
        chosen:
          $ref: '#/components/schemas/ArrayModel'
          description: The fit whose calibration re-derived the azimuths of the solution.
        rx_calibration:
          type: array
          items:
            $ref: '#/components/schemas/RxCalibration'
          description: |-
            The calibration to put in the radar config's `rx_calibration` (the factory calibration,
            when given, times the chosen fit's correction), and its standard deviations.
        rx_calibration_sigma:
          type: array
          items:
            $ref: '#/components/schemas/RxCalibration'
        full:
          oneOf:
          - $ref: '#/components/schemas/ArrayFit'
          - type: 'null'
        nonlinear:
          $ref: '#/components/schemas/ArrayFit'
        rms_yaw_error_full_rad:
          type:
          - number
          - 'null'
          format: double
          description: Root of each fit's estimated mean square yaw error (rad).
        rms_yaw_error_nonlinear_rad:
          type: number
          format: double
        expected_linear_bias_rad:
          type: number
          format: double
          description: |-
            Standard deviation of the yaw bias a linear phase would leave in the non-linear fit,
            from the receivers' non-linear phase scatter (rad).
        azimuth_min_rad:
          type: number
          format: double
          description: Azimuths (LiDAR through the chosen extrinsic) the positions span (rad).
        azimuth_max_rad:
          type: number
          format: double
        azimuths_rad:
          type: array
          items:
            type: number
            format: double
          description: Azimuth of every position re-derived with the chosen calibration (rad).
        warnings:
          type: array
          items:
            type: string
    ArrayFit:
      type: object
      description: One of the two fits.
      required:
      - x_m
      - y_m
      - yaw_rad
      - sigma_x_m
      - sigma_y_m
      - sigma_yaw_rad
      - covariance
      - receivers
      - receivers_sigma
      - chi2_per_dof
      properties:
        x_m:
          type: number
          format: double
        y_m:
          type: number
          format: double
        yaw_rad:
          type: number
          format: double
        sigma_x_m:
          type: number
          format: double
          description: Standard deviations of x, y and yaw (m, m, rad).
        sigma_y_m:
          type: number
          format: double
        sigma_yaw_rad:
          type: number
          format: double
        covariance:
          type: array
          items:
            type: array
            items:
              type: number
              format: double
          description: Covariance of (x, y, yaw), row-major.
        receivers:
          type: array
          items:
            $ref: '#/components/schemas/RxCalibration'
          description: |-
            Each receiver's estimated remaining error (receiver 0 the reference, 1∠0), and their
            standard deviations (gain as a factor, phase in rad).
        receivers_sigma:
          type: array
          items:
            $ref: '#/components/schemas/RxCalibration'
        chi2_per_dof:
          type: number
          format: double
          description: Σ whitened residual² over the degrees of freedom, after the noise rescaling.
        jackknife_sigma_yaw_rad:
          type:
          - number
          - 'null'
          format: double
          description: The yaw's standard deviation by the jackknife over positions (each left out once).
    ArrayModel:
      type: string
      enum:
      - full
      - nonlinear
    ArrayPrior:
      type: object
      description: A Gaussian prior on the correction to a factory calibration (used when one is given).
      properties:
        phase_rad:
          type: number
          format: double
          description: Standard deviation of each receiver's phase correction (rad).
          default: 0.08726646259971647
        gain_db:
          type: number
          format: double
          description: Standard deviation of each receiver's gain correction (dB).
          default: 1.0
      additionalProperties: false
    ArrayResponse:
      type: object
      description: The array response of one detection (or a position's frames, averaged).
      required:
      - re
      - im
      - sigma
      - spacing_wavelengths
      properties:
        re:
          type: array
          items:
            type: number
            format: double
          description: |-
            Real and imaginary parts, per receiver, of its complex amplitude over receiver 0's
            (receiver 0 reads 1 + 0j), the configured `rx_calibration` divided out.
        im:
          type: array
          items:
            type: number
            format: double
        sigma:
          type: number
          format: double
          description: |-
            Standard deviation of each real component of every receiver's amplitude, receiver 0's
            included: its noise there shows as a common complex scale of the whole response.
        spacing_wavelengths:
          type: number
          format: double
          description: |-
            Element spacing in wavelengths at the RF frequency the amplitudes were measured at (the
            fitted samples' middle): the steering vector the phases follow.
    Cell:
      type: object
      description: One cell of the range–Doppler map.
      required:
      - range_bin
      - doppler_bin
      - beat_hz
      - doppler_hz
      - power_db
      properties:
        range_bin:
          type: integer
          minimum: 0
        doppler_bin:
          type: integer
          minimum: 0
        beat_hz:
          type: number
          format: double
          description: Beat frequency of the range bin (Hz; negative bins for complex sampling).
        doppler_hz:
          type: number
          format: double
        power_db:
          type: number
          format: double
          description: Power summed over antennas (dB, arbitrary reference shared by all cells of a frame).
    Check:
      type: object
      description: One tolerance checked against a solution.
      required:
      - name
      - limit
      - pass
      properties:
        name:
          type: string
        value:
          type:
          - number
          - 'null'
          format: double
          description: Absent when the solve could not compute it (no protocol with too few pairs).
        limit:
          type: number
          format: double
        pass:
          type: boolean
    Correspondence:
      type: object
      required:
      - position
      - source
      - excluded
      properties:
        position:
          type: integer
          format: int64
        tag:
          type: integer
          description: |-
            The tag's index in the radar config (0 with one tag): a position holds one
            correspondence per tag seen there.
          minimum: 0
        source:
          $ref: '#/components/schemas/PairingSource'
        radar:
          oneOf:
          - $ref: '#/components/schemas/SideAggregate'
          - type: 'null'
        lidar:
          oneOf:
          - $ref: '#/components/schemas/SideAggregate'
          - type: 'null'
        lost:
          $ref: '#/components/schemas/LostCounts'
          description: Samples of each sensor lost at this position (arrived, dropped before detection).
        excluded:
          type: boolean
          description: Left out of solves (kept for the record).
        matched:
          oneOf:
          - $ref: '#/components/schemas/Matched'
            description: 'Several tags: how the LiDAR board was told to be this tag''s.'
          - type: 'null'
        unmatched:
          type:
          - string
          - 'null'
          description: 'Several tags: why boards were seen here but none could be told to be this tag''s.'
        t_start_s:
          type:
          - number
          - 'null'
          format: double
          description: The time span the aggregates cover (s; automatic positions only).
        t_end_s:
          type:
          - number
          - 'null'
          format: double
    Coverage:
      type: object
      description: |-
        The field of view's nine sectors with the usable correspondences in each, and the one to
        fill next.
      required:
      - sectors
      - positions
      properties:
        sectors:
          type: array
          items:
            $ref: '#/components/schemas/Sector'
          description: Near, mid, far (thirds of `solver.max_range_m`) by right, centre, left (beyond ±20°).
        next:
          oneOf:
          - $ref: '#/components/schemas/Sector'
            description: |-
              The emptiest sector (the first of equals in the order near, mid, far; right, centre,
              left), where the tag should stand next; `None` once every sector holds two.
          - type: 'null'
        positions:
          type: integer
          description: Usable correspondences (radar side found, not excluded), over all tags.
          minimum: 0
    CreateSession:
      type: object
      description: A session as a station asks for it.
      required:
      - station
      - radar
      properties:
        id:
          type:
          - string
          - 'null'
          description: |-
            A chosen id (1–64 of A–Z a–z 0–9 _ -), e.g. the vehicle's name on Zenoh; generated
            when absent. An id in use is a conflict.
          maxLength: 64
          minLength: 1
          pattern: ^[A-Za-z0-9_-]+$
        station:
          type: string
          description: The calibration station; with tokens on, the caller's own.
          maxLength: 128
          minLength: 1
          pattern: ^[A-Za-z0-9_-]+$
        vehicle:
          type:
          - string
          - 'null'
          description: The vehicle being calibrated, e.g. its VIN.
          maxLength: 128
        radar:
          $ref: '#/components/schemas/RadarConfig'
        lidar:
          $ref: '#/components/schemas/LidarConfig'
        solver:
          $ref: '#/components/schemas/SolveOptions'
        pairing:
          $ref: '#/components/schemas/PairingConfig'
        tolerances:
          $ref: '#/components/schemas/Tolerances'
        export:
          $ref: '#/components/schemas/ExportConfig'
        walk:
          oneOf:
          - $ref: '#/components/schemas/WalkConfig'
            description: |-
              A tag walked through the view: pair uploads by their timestamps, not by positions or
              stillness.
          - type: 'null'
        rx_calibration_from:
          type:
          - string
          - 'null'
          description: |-
            Another session of the same station whose latest solution self-calibrated the radar's
            array: its `array.rx_calibration` becomes this session's `radar.rx_calibration`, so a
            radar calibrated once keeps its calibration in later sessions.
          maxLength: 64
          minLength: 1
          pattern: ^[A-Za-z0-9_-]+$
      additionalProperties: false
    Detection:
      type: object
      description: A tag found in a frame, in the radar frame (x along boresight, y left).
      required:
      - range_m
      - azimuth_rad
      - x_m
      - y_m
      - doppler_hz
      - modulation_hz
      - upper_hz
      - snr_db
      - peak_to_clutter_db
      - upper_cell
      - quality
      properties:
        range_m:
          type: number
          format: double
        azimuth_rad:
          type: number
          format: double
        x_m:
          type: number
          format: double
        y_m:
          type: number
          format: double
        doppler_hz:
          type: number
          format: double
        radial_speed_mps:
          type:
          - number
          - 'null'
          format: double
          description: |-
            Its speed away from the radar (m/s), from the harmonics' Doppler split, when
            `processing.max_radial_speed_mps` allows motion and the lower harmonic was found; the
            range is taken with that Doppler out.
        modulation_hz:
          type: number
          format: double
          description: The tag's modulation frequency as measured (midpoint of the two harmonics).
        upper_hz:
          type: number
          format: double
          description: Refined frequencies of the upper and lower harmonic (Hz).
        lower_hz:
          type:
          - number
          - 'null'
          format: double
        snr_db:
          type: number
          format: double
          description: Peak cell over the median of the search region (dB).
        peak_to_clutter_db:
          type: number
          format: double
          description: Peak cell over the strongest zero-Doppler (static clutter) cell of the frame (dB).
        upper_cell:
          $ref: '#/components/schemas/Cell'
        lower_cell:
          oneOf:
          - $ref: '#/components/schemas/Cell'
          - type: 'null'
        quality:
          $ref: '#/components/schemas/Quality'
        array_response:
          oneOf:
          - $ref: '#/components/schemas/ArrayResponse'
            description: |-
              What each receiver saw of the tag relative to receiver 0, for array self-calibration
              (boxed: a not-found outcome need not carry its room).
          - type: 'null'
    DetectionDetail:
      oneOf:
      - $ref: '#/components/schemas/TagOutcome'
      - $ref: '#/components/schemas/LidarOutcome'
      - $ref: '#/components/schemas/RadarTags'
        description: 'A radar frame of a session with several tags: one outcome per configured tag.'
      - $ref: '#/components/schemas/LidarBoards'
        description: |-
          A LiDAR scan of a session with several tags: every board found (none found is a
          `Lidar` not-found outcome).
      - $ref: '#/components/schemas/Lost'
      description: |-
        The detector output kept with a detection: the radar's or the LiDAR's. Sent as the
        outcome itself; the store reads it back by the record's sensor ([`DetectionDetail::stored`]).
    DetectionRecord:
      type: object
      required:
      - id
      - session_id
      - sensor
      - received_at_s
      - detail
      - frame
      properties:
        id:
          type: integer
          format: int64
        session_id:
          type: string
        sensor:
          $ref: '#/components/schemas/Sensor'
        position:
          type:
          - integer
          - 'null'
          format: int64
        timestamp_s:
          type:
          - number
          - 'null'
          format: double
        received_at_s:
          type: number
          format: double
        xy_m:
          type:
          - array
          - 'null'
          items:
            type: number
            format: double
        detail:
          $ref: '#/components/schemas/DetectionDetail'
          description: The detector's output, found or not found.
        frame:
          $ref: '#/components/schemas/FrameMeta'
    DopplerSide:
      type: string
      enum:
      - expected
      - both
    ErrorBody:
      type: object
      description: The body of every error answer.
      required:
      - error
      properties:
        error:
          $ref: '#/components/schemas/ErrorInfo'
    ErrorInfo:
      type: object
      required:
      - code
      - message
      properties:
        code:
          type: string
          description: |-
            Stable, machine-readable, the same over Zenoh: malformed_request, unauthorized,
            forbidden, not_found, method_not_allowed, conflict, lease_lost, payload_too_large,
            unsupported_media_type, invalid_body, invalid_config, invalid_frame, invalid_scan,
            shape_mismatch, unsupported_dtype, fiducial_not_found, degenerate_pairs,
            request_timeout, internal, unavailable (Zenoh only: unknown_key, invalid_attachment).
        message:
          type: string
          description: 'For a person: what is wrong and, where it helps, what to do.'
        detail: {}
    EventKind:
      type: string
      enum:
      - detection
      - correspondence
      - solution
      - ready
      - resync
    ExportConfig:
      type: object
      description: The frames an export names, and the one coordinate the calibration cannot see.
      properties:
        parent_frame:
          type: string
          description: The LiDAR's frame id (tf, URDF link, Autoware parent).
          default: lidar
        child_frame:
          type: string
          description: The radar's frame id.
          default: radar
        child_z_m:
          type:
          - number
          - 'null'
          format: double
          description: |-
            The radar's height in the LiDAR frame (m), as mounted (typically negative: a bumper
            radar below a roof LiDAR). The planar calibration does not estimate it; without it the
            exports write 0 and say so.
          default: null
      additionalProperties: false
    Extrinsic:
      type: object
      description: 'Radar → LiDAR transform: p_L = R(yaw) p_R + (x, y).'
      required:
      - x_m
      - y_m
      - yaw_rad
      properties:
        x_m:
          type: number
          format: double
        y_m:
          type: number
          format: double
        yaw_rad:
          type: number
          format: double
    Extrinsics:
      allOf:
      - $ref: '#/components/schemas/SolutionView'
      - type: object
        required:
        - transform
        properties:
          transform:
            $ref: '#/components/schemas/Transform'
      description: |-
        The JSON answer of both doors: the latest solution with its transform in the forms a
        JSON client uses.
    FrameMeta:
      type: object
      description: 'What is kept of an uploaded frame or scan: its description, never its samples.'
      required:
      - bytes
      - media_type
      - shape
      properties:
        bytes:
          type: integer
          format: u-int64
          minimum: 0
        media_type:
          type: string
        dtype:
          type:
          - string
          - 'null'
        shape:
          type: array
          items:
            type: integer
            minimum: 0
    Geometry:
      type: object
      required:
      - spread_ratio
      - warnings
      - empty_sectors
      properties:
        spread_ratio:
          type: number
          format: double
          description: 'Smaller over larger singular value of the centred radar positions: 0 for collinear.'
        warnings:
          type: array
          items:
            type: string
        empty_sectors:
          type: array
          items:
            type: string
          description: Sectors of the field of view with no position, e.g. "far left (10–15 m, > 20°)".
    GroundRemoval:
      oneOf:
      - type: object
        description: RANSAC plane fit to the dominant near-horizontal plane, refined by least squares.
        required:
        - threshold_m
        - max_tilt_rad
        - mode
        properties:
          threshold_m:
            type: number
            format: double
          max_tilt_rad:
            type: number
            format: double
          mode:
            type: string
            enum:
            - auto
      - type: object
        description: The floor is z = `floor_z_m` in the LiDAR frame.
        required:
        - floor_z_m
        - mode
        properties:
          floor_z_m:
            type: number
            format: double
          mode:
            type: string
            enum:
            - fixed_height
    LidarBoards:
      type: object
      description: |-
        The boards a scan (merged with its dwell) shows, most board-like first; which tag each is
        comes from pairing (the tags' distances, then the extrinsic).
      required:
      - boards
      properties:
        boards:
          type: array
          items:
            $ref: '#/components/schemas/LidarDetection'
      additionalProperties: false
    LidarConfig:
      type: object
      properties:
        ground:
          $ref: '#/components/schemas/GroundRemoval'
          default:
            max_tilt_rad: 0.2617993877991494
            mode: auto
            threshold_m: 0.06
        min_height_m:
          type: number
          format: double
          description: Height band above the floor searched (m).
          default: 0.1
        max_height_m:
          type: number
          format: double
          default: 2.5
        roi:
          oneOf:
          - $ref: '#/components/schemas/Roi'
          - type: 'null'
          default: null
        min_range_m:
          type: number
          format: double
          description: |-
            Points nearer than this (horizontal range, m) are ignored: the sensor's own vehicle
            (a roof rack's edge, the body under a roof mount) or stand.
          default: 0.8
        fiducial_size_m:
          type: number
          format: double
          description: 'Edge of the square fiducial board (m): 0.2 for the tag board.'
          default: 0.2
        min_extent_ratio:
          type: number
          format: double
          description: |-
            A ring's crossing of the board is this many sizes wide at least and at most (turned
            boards look narrower, sampling trims the edges).
          default: 0.5
        max_extent_ratio:
          type: number
          format: double
          default: 1.4
        fiducial_height_m:
          type:
          - number
          - 'null'
          format: double
          description: |-
            Prior: the fiducial's centre height in the LiDAR frame (m), e.g. 0 for a board at the
            sensor's height.
          default: null
        fiducial_height_above_floor_m:
          type:
          - number
          - 'null'
          format: double
          description: 'Prior: the fiducial''s centre height above the floor (m).'
          default: null
        radar_height_above_floor_m:
          type:
          - number
          - 'null'
          format: double
          description: 'Prior: the radar''s mounting height above the floor (m); the tag stands at about it.'
          default: null
        height_tolerance_m:
          type: number
          format: double
          description: How far the fiducial's centre may lie from a height prior (m).
          default: 0.15
        clearance_m:
          type: number
          format: double
          description: Nothing else may stand within this distance of the board at its height (m).
          default: 0.25
        max_curvature_per_m:
          type:
          - number
          - 'null'
          format: double
          description: |-
            Largest curvature towards the sensor across the line of sight (1/m): a flat board is 0,
            a 22 cm head 9. `null` turns the check off.
          default: 2.0
        depth_offset_m:
          type: number
          format: double
          description: |-
            The reference point lies this far behind the visible surface's centroid along the line
            of sight (m): 0 for the tag board, edge/√3 for a trihedral behind its foam board.
          default: 0.0
        seed:
          type: integer
          format: u-int64
          default: 0
          minimum: 0
      additionalProperties: false
    LidarDetection:
      type: object
      required:
      - x_m
      - y_m
      - z_m
      - z_determined
      - height_above_floor_m
      - points
      - points_per_scan
      - scans
      - rings
      - cluster_points
      - spread_m
      - extent_m
      - candidates
      - verdict
      - floor
      properties:
        x_m:
          type: number
          format: double
        y_m:
          type: number
          format: double
        z_m:
          type: number
          format: double
          description: |-
            Mean height of the board's points in the LiDAR frame; the board's centre only when
            `z_determined` (two rings or more crossed it).
        z_determined:
          type: boolean
        height_above_floor_m:
          type: number
          format: double
          description: Height of the board's points above the fitted floor (m).
        points:
          type: integer
          description: Points on the board, in the whole (merged) cloud and per scan.
          minimum: 0
        points_per_scan:
          type: number
          format: double
        scans:
          type: integer
          minimum: 0
        rings:
          type: integer
          description: Rings (beams) that crossed the board.
          minimum: 0
        cluster_points:
          type: integer
          description: Points of the board and of its mount seen directly below it.
          minimum: 0
        spread_m:
          type: array
          items:
            type: number
            format: double
          description: Standard deviation of the board's points in x and y (m).
        extent_m:
          type: number
          format: double
          description: Widest ring crossing across the line of sight (m).
        curvature_per_m:
          type:
          - array
          - 'null'
          items:
            type: number
            format: double
          description: |-
            Curvature towards the sensor across the line of sight (1/m) and its standard error;
            `null` with too few points to fit it.
        candidates:
          type: integer
          minimum: 0
        verdict:
          $ref: '#/components/schemas/LidarVerdict'
        floor:
          $ref: '#/components/schemas/Plane'
    LidarFound:
      type: object
      required:
      - x_m
      - y_m
      - z_m
      - z_determined
      - height_above_floor_m
      - points
      - points_per_scan
      - scans
      - rings
      - cluster_points
      - spread_m
      - extent_m
      - candidates
      - verdict
      - floor
      - status
      properties:
        x_m:
          type: number
          format: double
        y_m:
          type: number
          format: double
        z_m:
          type: number
          format: double
          description: |-
            Mean height of the board's points in the LiDAR frame; the board's centre only when
            `z_determined` (two rings or more crossed it).
        z_determined:
          type: boolean
        height_above_floor_m:
          type: number
          format: double
          description: Height of the board's points above the fitted floor (m).
        points:
          type: integer
          description: Points on the board, in the whole (merged) cloud and per scan.
          minimum: 0
        points_per_scan:
          type: number
          format: double
        scans:
          type: integer
          minimum: 0
        rings:
          type: integer
          description: Rings (beams) that crossed the board.
          minimum: 0
        cluster_points:
          type: integer
          description: Points of the board and of its mount seen directly below it.
          minimum: 0
        spread_m:
          type: array
          items:
            type: number
            format: double
          description: Standard deviation of the board's points in x and y (m).
        extent_m:
          type: number
          format: double
          description: Widest ring crossing across the line of sight (m).
        curvature_per_m:
          type:
          - array
          - 'null'
          items:
            type: number
            format: double
          description: |-
            Curvature towards the sensor across the line of sight (1/m) and its standard error;
            `null` with too few points to fit it.
        candidates:
          type: integer
          minimum: 0
        verdict:
          $ref: '#/components/schemas/LidarVerdict'
        floor:
          $ref: '#/components/schemas/Plane'
        status:
          type: string
          enum:
          - found
    LidarNotFound:
      oneOf:
      - type: object
        required:
        - reason
        properties:
          reason:
            type: string
            enum:
            - no_floor
      - type: object
        required:
        - reason
        properties:
          reason:
            type: string
            enum:
            - nothing_in_band
      - type: object
        required:
        - segments
        - board_wide
        - too_tall
        - flat
        - crowded
        - curved
        - on_solid_base
        - part_of_larger
        - reason
        properties:
          segments:
            type: integer
            minimum: 0
          board_wide:
            type: integer
            minimum: 0
          scenery:
            type: integer
            description: Board-wide segments where the scans with the board elsewhere show something.
            minimum: 0
          too_tall:
            type: integer
            minimum: 0
          too_short:
            type: integer
            description: Crossed by fewer rings than the board's height holds at that range.
            minimum: 0
          flat:
            type: integer
            minimum: 0
          crowded:
            type: integer
            minimum: 0
          curved:
            type: integer
            minimum: 0
          on_solid_base:
            type: integer
            minimum: 0
          part_of_larger:
            type: integer
            minimum: 0
          off_mount:
            type: integer
            description: |-
              Held at one end by an upright pole that stands beside it, not under its middle (a
              hand on a held pole's top, with the arm reaching from it).
            minimum: 0
          reason:
            type: string
            enum:
            - no_candidate
      - type: object
        required:
        - candidates
        - heights_above_floor_m
        - reason
        properties:
          candidates:
            type: integer
            minimum: 0
          heights_above_floor_m:
            type: array
            items:
              type: number
              format: double
          reason:
            type: string
            enum:
            - prior_excludes
    LidarNotFoundNoCandidate:
      type: object
      required:
      - segments
      - board_wide
      - too_tall
      - flat
      - crowded
      - curved
      - on_solid_base
      - part_of_larger
      - reason
      - status
      properties:
        segments:
          type: integer
          minimum: 0
        board_wide:
          type: integer
          minimum: 0
        scenery:
          type: integer
          description: Board-wide segments where the scans with the board elsewhere show something.
          minimum: 0
        too_tall:
          type: integer
          minimum: 0
        too_short:
          type: integer
          description: Crossed by fewer rings than the board's height holds at that range.
          minimum: 0
        flat:
          type: integer
          minimum: 0
        crowded:
          type: integer
          minimum: 0
        curved:
          type: integer
          minimum: 0
        on_solid_base:
          type: integer
          minimum: 0
        part_of_larger:
          type: integer
          minimum: 0
        off_mount:
          type: integer
          description: |-
            Held at one end by an upright pole that stands beside it, not under its middle (a
            hand on a held pole's top, with the arm reaching from it).
          minimum: 0
        reason:
          type: string
          enum:
          - no_candidate
        status:
          type: string
          enum:
          - not_found
    LidarNotFoundNoFloor:
      type: object
      required:
      - reason
      - status
      properties:
        reason:
          type: string
          enum:
          - no_floor
        status:
          type: string
          enum:
          - not_found
    LidarNotFoundNothingInBand:
      type: object
      required:
      - reason
      - status
      properties:
        reason:
          type: string
          enum:
          - nothing_in_band
        status:
          type: string
          enum:
          - not_found
    LidarNotFoundPriorExcludes:
      type: object
      required:
      - candidates
      - heights_above_floor_m
      - reason
      - status
      properties:
        candidates:
          type: integer
          minimum: 0
        heights_above_floor_m:
          type: array
          items:
            type: number
            format: double
        reason:
          type: string
          enum:
          - prior_excludes
        status:
          type: string
          enum:
          - not_found
    LidarOutcome:
      oneOf:
      - $ref: '#/components/schemas/LidarFound'
      - $ref: '#/components/schemas/LidarNotFoundNoFloor'
      - $ref: '#/components/schemas/LidarNotFoundNothingInBand'
      - $ref: '#/components/schemas/LidarNotFoundNoCandidate'
      - $ref: '#/components/schemas/LidarNotFoundPriorExcludes'
    LidarVerdict:
      type: string
      enum:
      - good
      - ambiguous
    Lost:
      oneOf:
      - type: object
        required:
        - reason
        - status
        properties:
          reason:
            $ref: '#/components/schemas/LostReason'
          idempotency_key:
            type:
            - string
            - 'null'
            description: 'The sample''s idempotency key: the same sample detected later makes up for it.'
          status:
            type: string
            enum:
            - lost
      description: |-
        A sample that arrived but was never detected on: kept so that a session can say which
        positions lost data, rather than solve silently on fewer.
    LostCounts:
      type: object
      description: Lost samples per sensor.
      required:
      - radar
      - lidar
      properties:
        radar:
          type: integer
          minimum: 0
        lidar:
          type: integer
          minimum: 0
    LostReason:
      type: string
      enum:
      - queue_full
    MapMark:
      type: object
      required:
      - harmonic
      - beat_hz
      - doppler_hz
      - power_db
      properties:
        harmonic:
          type: string
          description: '`upper` or `lower`.'
        beat_hz:
          type: number
          format: double
        doppler_hz:
          type: number
          format: double
        power_db:
          type: number
          format: double
    Matched:
      type: object
      description: How a board was matched with a tag, when several tags stand in view.
      required:
      - by
      - worst_m
      properties:
        by:
          $ref: '#/components/schemas/MatchedBy'
        worst_m:
          type: number
          format: double
          description: |-
            By distances: the largest |radar − LiDAR| distance mismatch among the position's tags;
            by extrinsic: how far the extrinsic puts the tag from its board (m).
    MatchedBy:
      type: string
      enum:
      - distances
      - extrinsic
    MeanStd:
      type: object
      required:
      - mean
      - std
      properties:
        mean:
          type: number
          format: double
        std:
          type: number
          format: double
    Method:
      type: string
      enum:
      - kabsch
      - robust
      - weighted
    NoiseModel:
      type: object
      description: Measurement noise for the weighted refinement.
      properties:
        sigma_range_m:
          type: number
          format: double
          default: 0.01
        sigma_azimuth_rad:
          type: number
          format: double
          default: 0.004363323129985824
        sigma_lidar_m:
          type: number
          format: double
          description: Isotropic noise of the LiDAR centroid (m), folded into the radar's polar terms.
          default: 0.01
    NotFound:
      oneOf:
      - type: object
        required:
        - peak_db
        - threshold_db
        - reason
        properties:
          peak_db:
            type: number
            format: double
          threshold_db:
            type: number
            format: double
          reason:
            type: string
            enum:
            - nothing_above_threshold
      - type: object
        required:
        - edge
        - beat_hz
        - doppler_hz
        - reason
        properties:
          edge:
            type: string
          beat_hz:
            type: number
            format: double
          doppler_hz:
            type: number
            format: double
          reason:
            type: string
            enum:
            - peak_on_region_edge
      - type: object
        required:
        - expected_hz
        - reason
        properties:
          expected_hz:
            type: number
            format: double
          reason:
            type: string
            enum:
            - lower_harmonic_missing
      - type: object
        required:
        - beat_hz
        - doppler_hz
        - lower_db
        - peak_db
        - reason
        properties:
          beat_hz:
            type: number
            format: double
          doppler_hz:
            type: number
            format: double
          lower_db:
            type: number
            format: double
          peak_db:
            type: number
            format: double
          reason:
            type: string
            enum:
            - upper_harmonic_missing
      - type: object
        required:
        - detail
        - reason
        properties:
          detail:
            type: string
          reason:
            type: string
            enum:
            - music_failed
      - type: object
        required:
        - harmonic
        - of_modulation_hz
        - beat_hz
        - peak_db
        - threshold_db
        - reason
        properties:
          harmonic:
            type: integer
            format: int32
          of_modulation_hz:
            type: number
            format: double
          beat_hz:
            type: number
            format: double
          peak_db:
            type: number
            format: double
          threshold_db:
            type: number
            format: double
          reason:
            type: string
            enum:
            - hidden_by_harmonic
      description: Why no tag was reported.
    PairingConfig:
      type: object
      description: How uploads become correspondences (see `session::pairing`).
      properties:
        still_tolerance_m:
          type: number
          format: double
          description: How far a detection may lie from its segment's median and still belong to it (m).
          default: 0.05
        dwell_s:
          type: number
          format: double
          description: How long both sensors must be still for a position to count (s).
          default: 1.0
        min_frames:
          type: integer
          description: Fewest found detections per sensor in a position.
          default: 3
          minimum: 0
        break_frames:
          type: integer
          description: Consecutive detections away from a segment that end it (fewer are strays).
          default: 2
          minimum: 0
        lidar_merge_scans:
          type: integer
          description: |-
            Most LiDAR scans merged into one detection (this one included): each scan is detected
            with the session's earlier scans of its dwell. 1 detects each scan alone; at most 20.
          default: 10
          minimum: 0
        lidar_merge_window_s:
          type: number
          format: double
          description: Scans without a `position` merge when taken within this long of each other (s).
          default: 1.0
        association_tolerance_m:
          type: number
          format: double
          description: |-
            Several tags: how far a distance between two tags may differ between the sensors for
            a board assignment (m): about 3σ of a difference of two distances, each off by up to
            the radar's ≲ 1 cm and the LiDAR board centroid's ≲ 2 cm.
          default: 0.1
        association_gate_m:
          type: number
          format: double
          description: |-
            Several tags: how near the solved extrinsic must put a tag to a board for it to be that
            tag's, where the distances could not tell (m).
          default: 0.25
      additionalProperties: false
    PairingSource:
      type: string
      enum:
      - explicit
      - automatic
    PatchCorrespondence:
      type: object
      required:
      - excluded
      properties:
        excluded:
          type: boolean
          description: Leave the position's tag out of solves (true) or put it back (false).
      additionalProperties: false
    Plane:
      type: object
      description: A floor plane n·p + d = 0 with n pointing up.
      required:
      - normal
      - d
      properties:
        normal:
          type: array
          items:
            type: number
            format: double
        d:
          type: number
          format: double
    Processing:
      type: object
      description: Processing knobs; every field has a documented default.
      properties:
        range_fft_size:
          type: integer
          description: Range FFT length (zero-padded; ≥ samples_per_chirp). Default 1024.
          default: 1024
          minimum: 0
        doppler_fft_size:
          type: integer
          description: Doppler FFT length (zero-padded; ≥ chirps_per_frame). Default 1024.
          default: 1024
          minimum: 0
        range_window:
          $ref: '#/components/schemas/Window'
          description: Fast-time window of the coarse range FFT. Default Hann.
          default: hann
        doppler_window:
          $ref: '#/components/schemas/Window'
          description: Slow-time window of the coarse Doppler FFT. Default Hann.
          default: hann
        refine_window:
          $ref: '#/components/schemas/Window'
          description: |-
            Slow-time window of the refinement's DFT at the tag's Doppler. Default rectangular: the
            tag's band holds no static clutter, so the window only costs SNR there.
          default: rectangular
        music_range_grid_m:
          type: number
          format: double
          description: MUSIC range grid step (m). Default 0.02.
          default: 0.02
        music_angle_grid_rad:
          type: number
          format: double
          description: MUSIC angle grid step (rad). Default 0.25° = 0.004363 rad.
          default: 0.004363323129985824
        off_grid_refinement:
          type: boolean
          description: Refine MUSIC peaks off the grid (golden-section on the pseudo-spectrum). Default true.
          default: true
        subarray_len:
          type:
          - integer
          - 'null'
          description: |-
            MUSIC subarray length in decimated samples; `null` picks 25 % of the decimated length
            (the corner-reflector baseline: 40 %).
          default: null
          minimum: 0
        detection_threshold_db:
          type: number
          format: double
          description: Peak power over the region's median power needed to declare a detection (dB). Default 10.
          default: 10.0
        lower_harmonic_max_drop_db:
          type: number
          format: double
          description: The lower harmonic is accepted when no more than this below the upper one (dB). Default 12.
          default: 12.0
        require_lower_harmonic:
          type: boolean
          description: 'Make a missing lower harmonic a not-found instead of falling back to upper − f_m. With `max_radial_speed_mps` above 0 it always is: only the harmonics'' split takes the Doppler out of the range.'
          default: false
        doppler_side:
          $ref: '#/components/schemas/DopplerSide'
          description: Searches the tag's lane (`expected`) or the whole Doppler axis (`both`). Default `expected`.
          default: expected
        angle_snapshot_groups:
          type: integer
          description: Chirp groups that give the angle MUSIC its snapshots. Default 4.
          default: 4
          minimum: 0
        max_oscillator_offset_ppm:
          type: number
          format: double
          description: Largest oscillator offset the search tolerates (ppm). Default 2000.
          default: 2000.0
        max_radial_speed_mps:
          type: number
          format: double
          description: |-
            Fastest the tag may move towards or away from the radar (m/s), for a tag walked through
            the view. Motion shifts both harmonics by its Doppler f_D = 2 v_r / λ: the upper to
            ν + f_D and the lower's image to ν − f_D, so the lower is searched that far off the
            upper's mirror, and f_D (half their Doppler difference) is taken out of the range. At
            most λ / (8 T_r), where that difference would wrap (3 m/s on the paper's radar). A tag
            moving faster is refused: walked away, `lower_harmonic_missing`; towards,
            `upper_harmonic_missing`. Default 0: a tag standing still.
          default: 0.0
      additionalProperties: false
    Protocol:
      type: object
      required:
      - train_size
      - repeats
      - train_rmse
      - test_rmse
      properties:
        train_size:
          type: integer
          minimum: 0
        repeats:
          type: integer
          minimum: 0
        train_rmse:
          $ref: '#/components/schemas/MeanStd'
          description: RMSE on the pairs each Kabsch fit was solved on, and on the held-out rest (m).
        test_rmse:
          $ref: '#/components/schemas/MeanStd'
    Quality:
      type: object
      required:
      - verdict
      - notes
      properties:
        verdict:
          $ref: '#/components/schemas/TagVerdict'
        notes:
          type: array
          items:
            type: string
    RadarConfig:
      type: object
      description: |-
        A radar and the tags it looks for: exactly one of `tag` (one tag) and `tags` (several, at
        most 16, separable in range or Doppler).
      required:
      - carrier_hz
      - bandwidth_hz
      - sample_rate_hz
      - samples_per_chirp
      - chirps_per_frame
      - chirp_interval_s
      - rx_antennas
      - antenna_spacing_wavelengths
      - sampling
      properties:
        carrier_hz:
          type: number
          format: double
          description: RF frequency at the chirp's first sample (the sweep's start; TI's `startFreq`) (Hz).
        bandwidth_hz:
          type: number
          format: double
          description: Sweep over the sampled part of the chirp (Hz).
        sample_rate_hz:
          type: number
          format: double
        samples_per_chirp:
          type: integer
          minimum: 0
        chirps_per_frame:
          type: integer
          minimum: 0
        chirp_interval_s:
          type: number
          format: double
          description: Start-to-start time of consecutive chirps T_r (s).
        rx_antennas:
          type: integer
          minimum: 0
        antenna_spacing_wavelengths:
          type: number
          format: double
          description: Element spacing d in wavelengths at `carrier_hz`.
        sampling:
          $ref: '#/components/schemas/Sampling'
        tag:
          oneOf:
          - $ref: '#/components/schemas/TagConfig'
            description: The tag, when there is one; give `tags` instead for several.
          - type: 'null'
        tags:
          type:
          - array
          - 'null'
          items:
            $ref: '#/components/schemas/TagConfig'
          description: Several tags, told apart by their modulation frequencies; detections carry the index.
        processing:
          $ref: '#/components/schemas/Processing'
        rx_calibration:
          type:
          - array
          - 'null'
          items:
            $ref: '#/components/schemas/RxCalibration'
          description: Factory calibration of the receivers, one per antenna; absent means ideal receivers.
        range_bias_m:
          type: number
          format: double
          description: Known constant range offset of this radar (m), subtracted from every measured range.
      additionalProperties: false
    RadarTags:
      type: object
      description: One outcome per configured tag, in the config's order (`tag` indexes it).
      required:
      - tags
      properties:
        tags:
          type: array
          items:
            $ref: '#/components/schemas/TagOutcome'
      additionalProperties: false
    RegionMap:
      type: object
      required:
      - tag
      - modulation_hz
      - beat_hz
      - range_m
      - doppler_hz
      - power_db
      - search
      - harmonics
      properties:
        tag:
          type: integer
          description: The tag's index in the radar config.
          minimum: 0
        modulation_hz:
          type: number
          format: double
        beat_hz:
          type: array
          items:
            type: number
            format: double
          description: |-
            Each row's beat frequency (Hz), ascending: both harmonics' bands of the tag (a pooled
            row's is its bins' mean).
        range_m:
          type: array
          items:
            type: number
            format: double
          description: |-
            The tag range a row's beat would mean were it the upper harmonic, (f_b − f_m) in metres
            (the lower harmonic's band reads negative for real sampling).
        doppler_hz:
          type: array
          items:
            type: number
            format: double
          description: Each column's Doppler frequency (Hz), ascending over [−1/(2T_r), 1/(2T_r)).
        power_db:
          type: array
          items:
            type: array
            items:
              type: number
              format: float
          description: |-
            Power summed over antennas in dB above the map's median, `[row][column]`, 0.1 dB steps;
            a pooled cell is its cells' maximum.
        search:
          $ref: '#/components/schemas/SearchOutline'
          description: Where the upper harmonic was searched.
        harmonics:
          type: array
          items:
            $ref: '#/components/schemas/MapMark'
          description: The harmonics found (none when the tag was not found).
    Roi:
      type: object
      description: Optional region of interest in the LiDAR frame.
      required:
      - min_range_m
      - max_range_m
      - min_azimuth_rad
      - max_azimuth_rad
      properties:
        min_range_m:
          type: number
          format: double
        max_range_m:
          type: number
          format: double
        min_azimuth_rad:
          type: number
          format: double
        max_azimuth_rad:
          type: number
          format: double
      additionalProperties: false
    RxCalibration:
      type: object
      description: Per-receiver complex gain from the radar's factory calibration; the detector divides it out.
      required:
      - gain
      - phase_rad
      properties:
        gain:
          type: number
          format: double
        phase_rad:
          type: number
          format: double
      additionalProperties: false
    Sampling:
      type: string
      enum:
      - real
      - complex
    SearchOutline:
      type: object
      required:
      - beat_hz
      - doppler_hz
      properties:
        beat_hz:
          type: array
          items:
            type: number
            format: double
          description: 'Beat frequencies searched for the upper harmonic (Hz): [low, high].'
        doppler_hz:
          type: array
          items:
            type: array
            items:
              type: number
              format: double
          description: |-
            Doppler intervals searched (Hz), each [low, high], ascending: the tag's lane less the
            clutter band around zero.
    Sector:
      type: object
      description: |-
        One of the nine parts of the field of view the guidance counts positions in: near, mid and
        far (thirds of the farthest range) by right, centre and left (beyond ±20°).
      required:
      - label
      - band
      - side
      - range_m
      - azimuth_rad
      - count
      - centre_xy_m
      properties:
        label:
          type: string
          description: e.g. "far left (10–15+ m, azimuth > 20°)".
        band:
          type: string
          description: '`near`, `mid` or `far`.'
        side:
          type: string
          description: '`right`, `centre` or `left`.'
        range_m:
          type: array
          items:
            type: number
            format: double
          description: '[nearest, farthest] range (m); the far band''s upper end is the farthest range.'
        azimuth_rad:
          type: array
          items:
            type: number
            format: double
          description: '[from, to] azimuth (rad), ±π/2 at the open sides.'
        count:
          type: integer
          description: Radar positions inside.
          minimum: 0
        centre_xy_m:
          type: array
          items:
            type: number
            format: double
          description: 'Where to stand a tag in it: the middle of its range and azimuth, radar frame (m).'
    Sensor:
      type: string
      enum:
      - radar
      - lidar
    Session:
      type: object
      required:
      - id
      - station
      - config
      - created_at_s
      properties:
        id:
          type: string
        station:
          type: string
        vehicle:
          type:
          - string
          - 'null'
        config:
          $ref: '#/components/schemas/SessionConfig'
        created_at_s:
          type: number
          format: double
          description: Unix time (s).
    SessionConfig:
      type: object
      description: Everything fixed when a session is created.
      required:
      - radar
      properties:
        radar:
          $ref: '#/components/schemas/RadarConfig'
        lidar:
          $ref: '#/components/schemas/LidarConfig'
        solver:
          $ref: '#/components/schemas/SolveOptions'
        pairing:
          $ref: '#/components/schemas/PairingConfig'
        tolerances:
          $ref: '#/components/schemas/Tolerances'
        export:
          $ref: '#/components/schemas/ExportConfig'
          description: Frame names and the mounting height the exports use.
        walk:
          oneOf:
          - $ref: '#/components/schemas/WalkConfig'
            description: |-
              A tag walked through the view instead of held still at positions: uploads are paired
              by their timestamps (see `calib::walk`).
          - type: 'null'
    SessionEvent:
      type: object
      required:
      - kind
      properties:
        kind:
          $ref: '#/components/schemas/EventKind'
        detection_id:
          type:
          - integer
          - 'null'
          format: int64
          description: The stored detection (`detection` notices).
        sensor:
          oneOf:
          - $ref: '#/components/schemas/Sensor'
          - type: 'null'
    SessionPage:
      type: object
      required:
      - items
      properties:
        items:
          type: array
          items:
            $ref: '#/components/schemas/Session'
          description: Oldest first.
        next:
          type:
          - string
          - 'null'
          description: Cursor of the next page; absent on the last.
    SideAggregate:
      type: object
      description: One sensor's aggregate at a position.
      required:
      - x_m
      - y_m
      - found
      - frames
      - spread_m
      properties:
        x_m:
          type: number
          format: double
          description: |-
            Per-axis median (robust to a stray frame) of the found detections made on the most
            scans, in the sensor's frame.
        y_m:
          type: number
          format: double
        found:
          type: integer
          description: Found detections in the position.
          minimum: 0
        frames:
          type: integer
          description: Frames uploaded for this position, found or not.
          minimum: 0
        spread_m:
          type: array
          items:
            type: number
            format: double
          description: Standard deviation per axis (m) of the detections the position is taken from.
        scans:
          type: integer
          description: Scans merged in each of those detections (LiDAR dwells; 1 for radar frames).
          minimum: 0
        array_response:
          oneOf:
          - $ref: '#/components/schemas/ArrayResponse'
            description: |-
              Radar: the inverse-variance mean of those detections' array responses, for array
              self-calibration.
          - type: 'null'
    Solution:
      type: object
      required:
      - method
      - x_m
      - y_m
      - yaw_rad
      - matrix
      - rmse_m
      - residuals_m
      - inliers
      - covariance
      - geometry
      properties:
        method:
          $ref: '#/components/schemas/Method'
        x_m:
          type: number
          format: double
        y_m:
          type: number
          format: double
        yaw_rad:
          type: number
          format: double
        matrix:
          type: array
          items:
            type: array
            items:
              type: number
              format: double
        rmse_m:
          type: number
          format: double
          description: RMSE over the inliers (m).
        residuals_m:
          type: array
          items:
            type: number
            format: double
          description: Residual of every pair under the solution (m), outliers included.
        inliers:
          type: array
          items:
            type: integer
            minimum: 0
        covariance:
          type: array
          items:
            type: array
            items:
              type: number
              format: double
          description: |-
            Covariance of (x, y, yaw[, range bias]) under the noise model, from the weighted
            refinement of the inliers (computed for every method).
        range_bias_m:
          type:
          - number
          - 'null'
          format: double
        protocol:
          oneOf:
          - $ref: '#/components/schemas/Protocol'
          - type: 'null'
        leave_one_out_m:
          type:
          - array
          - 'null'
          items:
            type: number
            format: double
        geometry:
          $ref: '#/components/schemas/Geometry'
        array:
          oneOf:
          - $ref: '#/components/schemas/ArrayCalibration'
            description: 'The array self-calibration, when asked for: both fits, the one chosen and why.'
          - type: 'null'
    SolutionView:
      allOf:
      - $ref: '#/components/schemas/Solution'
      - type: object
        required:
        - positions
        - verdict
        - tolerances
        - solution_id
        - created_at_s
        properties:
          positions:
            type: array
            items:
              type: integer
              format: int64
            description: The positions (correspondence numbers) the solve used, in pair order.
          tags:
            type: array
            items:
              type: integer
              minimum: 0
            description: Each pair's tag, beside `positions` (all 0 with one tag).
          walk:
            oneOf:
            - $ref: '#/components/schemas/WalkSolution'
              description: |-
                A walked session's pairing by time: the clock offset used, the pairs the times gave
                and those its fit kept (`positions` is then empty).
            - type: 'null'
          verdict:
            $ref: '#/components/schemas/Verdict'
          tolerances:
            $ref: '#/components/schemas/Tolerances'
          solution_id:
            type: integer
            format: int64
          created_at_s:
            type: number
            format: double
            description: Unix time (s).
      description: A stored solution as the APIs answer it.
    SolveOptions:
      type: object
      properties:
        method:
          $ref: '#/components/schemas/Method'
          default: robust
        inlier_threshold_m:
          type: number
          format: double
          description: RANSAC inlier threshold (m).
          default: 0.1
        noise:
          $ref: '#/components/schemas/NoiseModel'
          default:
            sigma_azimuth_rad: 0.004363323129985824
            sigma_lidar_m: 0.01
            sigma_range_m: 0.01
        estimate_range_bias:
          type: boolean
          default: false
        protocol_train:
          type: integer
          description: 'The paper''s protocol: train size and repeats (skipped when there are too few pairs).'
          default: 6
          minimum: 0
        protocol_repeats:
          type: integer
          default: 50
          minimum: 0
        seed:
          type: integer
          format: u-int64
          default: 0
          minimum: 0
        max_range_m:
          type: number
          format: double
          description: Farthest fiducial range, for the field-of-view guidance (m).
          default: 15.0
        calibrate_array:
          type: boolean
          description: |-
            Estimate the radar's receiver gains and phases with the extrinsic, from the positions'
            array responses (see [`array`]); the azimuths are re-derived with the result.
          default: false
        array_prior:
          $ref: '#/components/schemas/ArrayPrior'
          description: The prior on the correction to the radar's factory calibration, when it has one.
          default:
            gain_db: 1.0
            phase_rad: 0.08726646259971647
      additionalProperties: false
    SolveOverrides:
      type: object
      description: |-
        What one solve changes of the session's solver options and tolerances: an absent field
        keeps the session's value, `noise` replaces the session's noise model whole.
      properties:
        method:
          oneOf:
          - $ref: '#/components/schemas/Method'
          - type: 'null'
        inlier_threshold_m:
          type:
          - number
          - 'null'
          format: double
          description: RANSAC inlier threshold (m).
        noise:
          oneOf:
          - $ref: '#/components/schemas/NoiseModel'
          - type: 'null'
        estimate_range_bias:
          type:
          - boolean
          - 'null'
        protocol_train:
          type:
          - integer
          - 'null'
          minimum: 0
        protocol_repeats:
          type:
          - integer
          - 'null'
          minimum: 0
        seed:
          type:
          - integer
          - 'null'
          format: u-int64
          minimum: 0
        max_range_m:
          type:
          - number
          - 'null'
          format: double
          description: Farthest fiducial range (m).
        calibrate_array:
          type:
          - boolean
          - 'null'
          description: Estimate the radar's receiver gains and phases with the extrinsic.
        tolerances:
          oneOf:
          - $ref: '#/components/schemas/ToleranceOverrides'
          - type: 'null'
      additionalProperties: false
    Status:
      type: object
      required:
      - status
      properties:
        status:
          type: string
          description: '`ok` (alive) or `ready` (the store answers).'
    StreamEvent:
      type: object
      description: |-
        One server-sent event as it crosses the wire (the document's schema of the stream's
        messages; the stream writes these two fields itself).
      required:
      - event
      - data
      properties:
        event:
          $ref: '#/components/schemas/EventKind'
          description: The event's name.
        data:
          type: string
          description: A `SessionEvent` as JSON, whose `kind` is `event`.
          contentMediaType: application/json
    TagConfig:
      type: object
      required:
      - modulation_hz
      - max_range_m
      - range_margin_m
      - min_doppler_hz
      properties:
        modulation_hz:
          type: number
          format: double
          description: Nominal ON-OFF modulation frequency f_m of the tag (Hz).
        max_range_m:
          type: number
          format: double
          description: Farthest range at which the tag is placed (m); sets Δf_max of the search region.
        range_margin_m:
          type: number
          format: double
          description: Tolerance α added beyond `max_range_m` (m).
        min_doppler_hz:
          type: number
          format: double
          description: 'β: the search region excludes |Doppler| below this (Hz), keeping static clutter out.'
      additionalProperties: false
    TagFound:
      type: object
      description: A tag found in a frame, in the radar frame (x along boresight, y left).
      required:
      - range_m
      - azimuth_rad
      - x_m
      - y_m
      - doppler_hz
      - modulation_hz
      - upper_hz
      - snr_db
      - peak_to_clutter_db
      - upper_cell
      - quality
      - status
      properties:
        range_m:
          type: number
          format: double
        azimuth_rad:
          type: number
          format: double
        x_m:
          type: number
          format: double
        y_m:
          type: number
          format: double
        doppler_hz:
          type: number
          format: double
        radial_speed_mps:
          type:
          - number
          - 'null'
          format: double
          description: |-
            Its speed away from the radar (m/s), from the harmonics' Doppler split, when
            `processing.max_radial_speed_mps` allows motion and the lower harmonic was found; the
            range is taken with that Doppler out.
        modulation_hz:
          type: number
          format: double
          description: The tag's modulation frequency as measured (midpoint of the two harmonics).
        upper_hz:
          type: number
          format: double
          description: Refined frequencies of the upper and lower harmonic (Hz).
        lower_hz:
          type:
          - number
          - 'null'
          format: double
        snr_db:
          type: number
          format: double
          description: Peak cell over the median of the search region (dB).
        peak_to_clutter_db:
          type: number
          format: double
          description: Peak cell over the strongest zero-Doppler (static clutter) cell of the frame (dB).
        upper_cell:
          $ref: '#/components/schemas/Cell'
        lower_cell:
          oneOf:
          - $ref: '#/components/schemas/Cell'
          - type: 'null'
        quality:
          $ref: '#/components/schemas/Quality'
        array_response:
          oneOf:
          - $ref: '#/components/schemas/ArrayResponse'
            description: |-
              What each receiver saw of the tag relative to receiver 0, for array self-calibration
              (boxed: a not-found outcome need not carry its room).
          - type: 'null'
        status:
          type: string
          enum:
          - found
    TagNotFoundHiddenByHarmonic:
      type: object
      required:
      - harmonic
      - of_modulation_hz
      - beat_hz
      - peak_db
      - threshold_db
      - reason
      - status
      properties:
        harmonic:
          type: integer
          format: int32
        of_modulation_hz:
          type: number
          format: double
        beat_hz:
          type: number
          format: double
        peak_db:
          type: number
          format: double
        threshold_db:
          type: number
          format: double
        reason:
          type: string
          enum:
          - hidden_by_harmonic
        status:
          type: string
          enum:
          - not_found
    TagNotFoundLowerHarmonicMissing:
      type: object
      required:
      - expected_hz
      - reason
      - status
      properties:
        expected_hz:
          type: number
          format: double
        reason:
          type: string
          enum:
          - lower_harmonic_missing
        status:
          type: string
          enum:
          - not_found
    TagNotFoundMusicFailed:
      type: object
      required:
      - detail
      - reason
      - status
      properties:
        detail:
          type: string
        reason:
          type: string
          enum:
          - music_failed
        status:
          type: string
          enum:
          - not_found
    TagNotFoundNothingAboveThreshold:
      type: object
      required:
      - peak_db
      - threshold_db
      - reason
      - status
      properties:
        peak_db:
          type: number
          format: double
        threshold_db:
          type: number
          format: double
        reason:
          type: string
          enum:
          - nothing_above_threshold
        status:
          type: string
          enum:
          - not_found
    TagNotFoundPeakOnRegionEdge:
      type: object
      required:
      - edge
      - beat_hz
      - doppler_hz
      - reason
      - status
      properties:
        edge:
          type: string
        beat_hz:
          type: number
          format: double
        doppler_hz:
          type: number
          format: double
        reason:
          type: string
          enum:
          - peak_on_region_edge
        status:
          type: string
          enum:
          - not_found
    TagNotFoundUpperHarmonicMissing:
      type: object
      required:
      - beat_hz
      - doppler_hz
      - lower_db
      - peak_db
      - reason
      - status
      properties:
        beat_hz:
          type: number
          format: double
        doppler_hz:
          type: number
          format: double
        lower_db:
          type: number
          format: double
        peak_db:
          type: number
          format: double
        reason:
          type: string
          enum:
          - upper_harmonic_missing
        status:
          type: string
          enum:
          - not_found
    TagOutcome:
      oneOf:
      - $ref: '#/components/schemas/TagFound'
      - $ref: '#/components/schemas/TagNotFoundNothingAboveThreshold'
      - $ref: '#/components/schemas/TagNotFoundPeakOnRegionEdge'
      - $ref: '#/components/schemas/TagNotFoundLowerHarmonicMissing'
      - $ref: '#/components/schemas/TagNotFoundUpperHarmonicMissing'
      - $ref: '#/components/schemas/TagNotFoundMusicFailed'
      - $ref: '#/components/schemas/TagNotFoundHiddenByHarmonic'
    TagVerdict:
      type: string
      description: Named `TagVerdict` in the OpenAPI document, apart from a solve's verdict object.
      enum:
      - good
      - degraded
    ToleranceOverrides:
      type: object
      description: What one solve changes of the session's tolerances.
      properties:
        max_rmse_m:
          type:
          - number
          - 'null'
          format: double
        max_test_rmse_m:
          type:
          - number
          - 'null'
          format: double
        max_sigma_xy_m:
          type:
          - number
          - 'null'
          format: double
        max_sigma_yaw_rad:
          type:
          - number
          - 'null'
          format: double
        min_inliers:
          type:
          - integer
          - 'null'
          minimum: 0
        max_positions_lost:
          type:
          - integer
          - 'null'
          minimum: 0
      additionalProperties: false
    Tolerances:
      type: object
      description: What a solution must meet for its verdict to be `pass`.
      properties:
        max_rmse_m:
          type: number
          format: double
          description: Largest RMSE over the inliers (m).
          default: 0.03
        max_test_rmse_m:
          type: number
          format: double
          description: Largest protocol test RMSE (mean over the repeats, m), when the protocol ran.
          default: 0.05
        max_sigma_xy_m:
          type: number
          format: double
          description: Largest one-sigma uncertainty of x and y (m) and of the yaw (rad).
          default: 0.01
        max_sigma_yaw_rad:
          type: number
          format: double
          default: 0.003490658503988659
        min_inliers:
          type: integer
          description: Fewest inlier correspondences.
          default: 6
          minimum: 0
        max_positions_lost:
          type: integer
          description: |-
            Most positions allowed to have lost a sensor's data in transit (`positions_lost`): 0
            unless the station has accepted a loss it cannot make good.
          default: 0
          minimum: 0
      additionalProperties: false
    Transform:
      type: object
      description: The transform in the forms a JSON client uses, beside the solution.
      required:
      - parent_frame
      - child_frame
      - translation_m
      - quaternion_xyzw
      - rpy_rad
      - matrix
      - estimated
      - z_source
      - verdict
      properties:
        parent_frame:
          type: string
        child_frame:
          type: string
        translation_m:
          type: array
          items:
            type: number
            format: double
          description: '[x, y, z] (m) of the child''s origin in the parent frame.'
        quaternion_xyzw:
          type: array
          items:
            type: number
            format: double
          description: '[x, y, z, w], the rotation child → parent.'
        rpy_rad:
          type: array
          items:
            type: number
            format: double
          description: '[roll, pitch, yaw] (rad), fixed axes x, y, z (as URDF''s `rpy` and tf2''s Euler).'
        matrix:
          type: array
          items:
            type: array
            items:
              type: number
              format: double
          description: 'Row-major homogeneous transform: p_parent = M · [p_child, 1].'
        estimated:
          type: array
          items:
            type: string
          description: The parameters the calibration estimated; the others are 0 or configured.
        z_source:
          type: string
          description: '`configured` (export.child_z_m) or `assumed_zero`.'
        verdict:
          type: string
          description: '`pass` or `fail`, as the solution''s verdict.'
    Verdict:
      type: object
      required:
      - pass
      - checks
      properties:
        pass:
          type: boolean
          description: Every check passed.
        checks:
          type: array
          items:
            $ref: '#/components/schemas/Check'
    WalkConfig:
      type: object
      description: 'A walked session: every radar frame paired with the LiDAR''s board track at its time.'
      required:
      - scan_period_s
      properties:
        scan_period_s:
          type: number
          format: double
          description: |-
            The LiDAR's scan period (s): a board's time is its scan's `timestamp` (the sweep
            straight ahead) plus the sweep's share of a turn to the board's azimuth,
            counter-clockwise.
        options:
          $ref: '#/components/schemas/WalkOptions'
      additionalProperties: false
    WalkOptions:
      type: object
      properties:
        clock_offset_s:
          type:
          - number
          - 'null'
          format: double
          description: |-
            The LiDAR clock's lead over the radar's (s); `None`: estimated within
            ±`max_offset_s`.
          default: null
        max_offset_s:
          type: number
          format: double
          default: 0.25
        max_gap_s:
          type: number
          format: double
          description: |-
            Longest gap between two LiDAR samples a radar time may fall in (s): a longer one is a
            lost board, not a straight walk.
          default: 0.25
        sigma_radar_m:
          type: number
          format: double
          description: One radar detection's and one LiDAR board centroid's position error (m, 1σ).
          default: 0.003
        sigma_lidar_m:
          type: number
          format: double
          default: 0.01
        sigma_time_s:
          type: number
          format: double
          description: 'The stamps'' error (s, 1σ): jitter, and the sweep''s time across the board.'
          default: 0.002
        max_speed_mps:
          type: number
          format: double
          description: |-
            Fastest the tag is carried (m/s): a LiDAR board farther from both its neighbours in the
            track than this allows (plus `outlier_m`) is another object the scan took for it.
          default: 2.0
        outlier_m:
          type: number
          format: double
          description: |-
            A pair whose residual exceeds this after a fit is left out of the next (m), and so is a
            board this far off any walk through its neighbours.
          default: 0.1
      additionalProperties: false
    WalkSolution:
      type: object
      description: A walk's extrinsic, with the offset it was paired at.
      required:
      - extrinsic
      - clock_offset_s
      - estimated_offset
      - pairs
      - paired
      - rmse_m
      properties:
        extrinsic:
          $ref: '#/components/schemas/Extrinsic'
        clock_offset_s:
          type: number
          format: double
          description: 'The LiDAR clock''s lead used (s): stated, or estimated.'
        estimated_offset:
          type: boolean
        pairs:
          type: integer
          description: Pairs the fit kept, of those the times gave.
          minimum: 0
        paired:
          type: integer
          minimum: 0
        rmse_m:
          type: number
          format: double
          description: Weighted root-mean-square residual of the pairs kept (m).
    Window:
      type: string
      enum:
      - rectangular
      - hann
      - blackman
  securitySchemes:
    station_token:
      type: http
      scheme: bearer
      description: A station's token from the service config ([tokens] station = "…")
tags:
- name: sessions
  description: A calibration session per vehicle
- name: uploads
  description: Radar frames and LiDAR scans
- name: correspondences
  description: Radar/LiDAR pairs by position
- name: solve
  description: Extrinsic solutions and their exports
- name: live
  description: 'What the station dashboard (`/ui`) watches: change events, region maps, coverage'
- name: operations
  description: Health, readiness, metrics
