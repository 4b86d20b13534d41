-- A radar detection's downsampled range–Doppler map (JSON, one map per tag, at most 64 KB
-- each), for the station dashboard. Not read with the detection: it is fetched on its own.
ALTER TABLE detections ADD COLUMN region_maps TEXT;
