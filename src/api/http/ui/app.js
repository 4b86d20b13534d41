// CalTag station dashboard. Hand-written, no dependencies: the service serves this file from
// its binary. Data comes from the /v1 routes with the station's token (kept in
// sessionStorage for this tab only); changes arrive on the session's event stream.
'use strict';

const TOKEN_KEY = 'caltag.token';
const $ = (id) => document.getElementById(id);
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === 'class') e.className = v;
    else if (k.startsWith('on')) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v);
  }
  for (const c of children) e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  return e;
}

function fmt(v, digits) {
  return v === null || v === undefined || !Number.isFinite(v) ? '—' : v.toFixed(digits);
}

class ApiFailure extends Error {
  constructor(status, code, message) {
    super(code + ': ' + message);
    this.status = status;
    this.code = code;
  }
}

// ---- the token -------------------------------------------------------------------------

let tokenWaiters = [];

function askToken(why) {
  const form = $('token-form');
  $('token-why').textContent = why;
  form.hidden = false;
  $('token').focus();
  return new Promise((resolve) => tokenWaiters.push(resolve));
}

function setupToken() {
  $('token-form').addEventListener('submit', (ev) => {
    ev.preventDefault();
    sessionStorage.setItem(TOKEN_KEY, $('token').value.trim());
    $('token').value = '';
    $('token-form').hidden = true;
    const waiters = tokenWaiters;
    tokenWaiters = [];
    waiters.forEach((w) => w());
  });
}

async function api(path, opts = {}) {
  for (;;) {
    const headers = Object.assign({}, opts.headers || {});
    const t = sessionStorage.getItem(TOKEN_KEY);
    if (t) headers.Authorization = 'Bearer ' + t;
    const r = await fetch(path, Object.assign({}, opts, { headers }));
    if (r.status === 401) {
      await askToken(t ? 'That token was refused: enter this station\'s token.'
        : 'This service needs the station\'s token.');
      continue;
    }
    if (!r.ok) {
      let code = String(r.status);
      let message = r.statusText;
      try {
        const b = await r.json();
        code = b.error.code;
        message = b.error.message;
      } catch (_) { /* not an error body */ }
      throw new ApiFailure(r.status, code, message);
    }
    return r;
  }
}

const getJson = async (path) => (await api(path)).json();

// ---- the sessions page -----------------------------------------------------------------

async function indexPage() {
  setupToken();
  const params = new URLSearchParams(location.search);
  $('station').value = params.get('station') || '';
  $('filter').addEventListener('submit', (ev) => {
    ev.preventDefault();
    const s = $('station').value.trim();
    location.search = s ? '?station=' + encodeURIComponent(s) : '';
  });
  const station = $('station').value.trim();
  const items = [];
  let after = null;
  try {
    // At most 20 pages of 500: the newest 10 000 sessions.
    for (let page = 0; page < 20; page++) {
      const q = new URLSearchParams({ limit: '500' });
      if (station) q.set('station', station);
      if (after) q.set('after', after);
      const p = await getJson('/v1/sessions?' + q);
      items.push(...p.items);
      if (!p.next) break;
      after = p.next;
    }
  } catch (e) {
    $('status').textContent = 'Could not list sessions: ' + e.message;
    $('status').className = 'error';
    return;
  }
  items.sort((a, b) => b.created_at_s - a.created_at_s);
  const body = $('sessions').querySelector('tbody');
  body.replaceChildren(...items.map((s) => el('tr', {},
    el('td', {}, el('a', { href: '/ui/sessions/' + encodeURIComponent(s.id) }, s.id)),
    el('td', {}, s.station),
    el('td', {}, s.vehicle || '—'),
    el('td', {}, new Date(s.created_at_s * 1000).toISOString().replace('T', ' ').slice(0, 19)),
    el('td', { class: 'num' }, tagCount(s.config)))));
  $('status').textContent = items.length + ' session' + (items.length === 1 ? '' : 's')
    + (station ? ' of station ' + station : '');
}

function tagCount(config) {
  const r = config.radar || {};
  return r.tags ? r.tags.length : 1;
}

// ---- one session -----------------------------------------------------------------------

const state = {
  id: null,
  session: null,
  correspondences: [],
  coverage: null,
  solution: null,
  latestRadar: null,
  pendingRadar: null,
  map: null,
  mapTag: 0,
  events: 0,
};

async function sessionPage() {
  setupToken();
  state.id = decodeURIComponent(location.pathname.split('/')[3] || '');
  $('title').textContent = 'Session ' + state.id;
  document.title = 'CalTag session ' + state.id;
  $('solve').addEventListener('click', solve);
  $('map-tag').addEventListener('change', () => {
    state.mapTag = Number($('map-tag').value);
    refreshMap().catch((e) => showError('map', e));
  });
  try {
    state.session = await getJson(base());
  } catch (e) {
    $('live').textContent = 'Session not available: ' + e.message;
    $('live').className = 'error';
    return;
  }
  const s = state.session;
  $('subtitle').textContent = 'Station ' + s.station + (s.vehicle ? ' · vehicle ' + s.vehicle : '')
    + ' · created ' + new Date(s.created_at_s * 1000).toISOString().replace('T', ' ').slice(0, 19) + ' UTC';
  const tags = tagCount(s.config);
  $('map-tag').replaceChildren(...Array.from({ length: tags }, (_, t) => el('option', { value: String(t) },
    'tag ' + t + ' (' + fmt(tagModulation(s.config, t) / 1e3, 1) + ' kHz)')));
  downloads();
  watch();
}

function base() {
  return '/v1/sessions/' + encodeURIComponent(state.id);
}

function tagModulation(config, t) {
  const r = config.radar || {};
  const tags = r.tags || (r.tag ? [r.tag] : []);
  return tags[t] ? tags[t].modulation_hz : NaN;
}

// Each part reloads on its own; a burst of events reloads each at most once per 150 ms.
const pending = new Set();
let timer = null;

function schedule(...parts) {
  parts.forEach((p) => pending.add(p));
  if (!timer) {
    timer = setTimeout(async () => {
      timer = null;
      const parts = [...pending];
      pending.clear();
      await Promise.all(parts.map((p) => ({
        corr: refreshCorrespondences, coverage: refreshCoverage, solution: refreshSolution,
        map: () => refreshMap(state.pendingRadar), radar: refreshLatestRadar,
      })[p]().catch((e) => showError(p, e))));
      drawPositions();
      document.body.dataset.refreshed = String(Number(document.body.dataset.refreshed || 0) + 1);
    }, 150);
  }
}

function showError(part, e) {
  $('live').textContent = 'Could not load ' + part + ': ' + e.message;
  $('live').className = 'error';
}

async function refreshCorrespondences() {
  state.correspondences = await getJson(base() + '/correspondences');
  drawCorrespondences();
}

async function refreshCoverage() {
  state.coverage = await getJson(base() + '/coverage');
  drawCoverage();
}

async function refreshSolution() {
  try {
    state.solution = await getJson(base() + '/extrinsics');
  } catch (e) {
    if (e.status !== 404) throw e;
    state.solution = null;
  }
  drawVerdict();
  drawCorrespondences();
}

async function refreshLatestRadar() {
  const radar = await getJson(base() + '/detections?sensor=radar');
  // A sample lost before detection (`status: lost`) has no map.
  const stored = radar.filter((d) => !(d.detail && d.detail.status === 'lost'));
  if (stored.length) await refreshMap(stored[stored.length - 1].id);
}

/// Detection `id`'s map (default: the one shown, for another tag); one without a map (a lost
/// sample) leaves the picture as it was.
async function refreshMap(id = state.latestRadar) {
  if (id === null || id === undefined) return;
  try {
    state.map = await getJson(base() + '/detections/' + id + '/map?tag=' + state.mapTag);
    state.latestRadar = id;
  } catch (e) {
    if (e.status !== 404) throw e;
    if (id !== state.latestRadar) return;
    state.map = null;
  }
  drawHeatmap();
}

// ---- the event stream ------------------------------------------------------------------

async function watch() {
  let wait = 1000;
  for (;;) {
    try {
      const r = await api(base() + '/events', { headers: { Accept: 'text/event-stream' } });
      const reader = r.body.getReader();
      const decoder = new TextDecoder();
      let buf = '';
      wait = 1000;
      for (;;) {
        const { value, done } = await reader.read();
        if (done) break;
        buf += decoder.decode(value, { stream: true }).replace(/\r\n?/g, '\n');
        let i;
        while ((i = buf.indexOf('\n\n')) >= 0) {
          handle(buf.slice(0, i));
          buf = buf.slice(i + 2);
        }
      }
      $('live').textContent = 'Event stream closed; reconnecting…';
    } catch (e) {
      $('live').textContent = 'Disconnected (' + e.message + '); reconnecting…';
    }
    $('live').className = '';
    await sleep(wait);
    wait = Math.min(wait * 2, 30000);
  }
}

function handle(block) {
  let kind = 'message';
  let data = '';
  for (const line of block.split('\n')) {
    if (line.startsWith(':')) continue;
    if (line.startsWith('event:')) kind = line.slice(6).trim();
    else if (line.startsWith('data:')) data += line.slice(5).trim();
  }
  if (kind === 'message' && !data) return;
  let e = {};
  try { e = JSON.parse(data || '{}'); } catch (_) { /* keep {} */ }
  state.events += 1;
  document.body.dataset.events = String(state.events);
  if (kind === 'ready' || kind === 'resync') {
    // Everything, once subscribed: nothing that changed before the subscription is missed.
    $('live').textContent = 'Live: watching for frames and scans.';
    $('live').className = '';
    schedule('corr', 'coverage', 'solution', 'radar');
  } else if (kind === 'detection') {
    if (e.sensor === 'radar' && e.detection_id !== undefined) {
      state.pendingRadar = e.detection_id;
      schedule('map');
    }
    schedule('corr', 'coverage');
  } else if (kind === 'correspondence') {
    schedule('corr', 'coverage');
  } else if (kind === 'solution') {
    schedule('solution');
  }
}

// ---- actions ---------------------------------------------------------------------------

async function solve() {
  const button = $('solve');
  button.disabled = true;
  $('verdict').textContent = 'Solving…';
  try {
    await api(base() + '/solve', {
      method: 'POST', headers: { 'Content-Type': 'application/json' }, body: '{}',
    });
    await refreshSolution();
    drawPositions();
  } catch (e) {
    $('verdict').textContent = 'Solve refused: ' + e.message;
    $('verdict').className = 'fail';
  } finally {
    button.disabled = false;
  }
}

async function setExcluded(c, excluded) {
  await api(base() + '/correspondences/' + c.position + '?tag=' + c.tag, {
    method: 'PATCH', headers: { 'Content-Type': 'application/json' },
    body: JSON.stringify({ excluded }),
  });
  await refreshCorrespondences();
  await refreshCoverage();
  drawPositions();
}

const EXPORTS = [
  ['Extrinsics (JSON)', '/extrinsics', 'json'],
  ['ROS parameters (YAML)', '/extrinsics/yaml', 'yaml'],
  ['URDF joint', '/extrinsics/urdf', 'urdf'],
  ['tf2 static transform (JSON)', '/extrinsics/tf', 'tf.json'],
  ['static_transform_publisher arguments', '/extrinsics/tf-params', 'txt'],
  ['Autoware sensor_kit calibration (YAML)', '/extrinsics/autoware', 'autoware.yaml'],
];

function downloads() {
  $('downloads').replaceChildren(...EXPORTS.map(([label, path, ext]) => {
    const a = el('a', { href: base() + path, download: 'caltag-' + state.id + '.' + ext }, label);
    // With tokens a plain link cannot carry the Authorization header: fetch, then save.
    a.addEventListener('click', async (ev) => {
      ev.preventDefault();
      try {
        const blob = await (await api(base() + path)).blob();
        const url = URL.createObjectURL(blob);
        const save = el('a', { href: url, download: a.getAttribute('download') });
        document.body.append(save);
        save.click();
        save.remove();
        setTimeout(() => URL.revokeObjectURL(url), 10000);
      } catch (e) {
        $('verdict').textContent = 'Download failed: ' + e.message;
      }
    });
    return el('li', {}, a);
  }));
}

// ---- drawing ---------------------------------------------------------------------------

/// Solution residuals by (position, tag), in metres.
function residuals() {
  const out = new Map();
  const s = state.solution;
  if (!s || !s.residuals_m) return out;
  s.positions.forEach((p, i) => out.set(p + ':' + ((s.tags && s.tags[i]) || 0), s.residuals_m[i]));
  return out;
}

function drawCorrespondences() {
  const res = residuals();
  const rows = state.correspondences.map((c) => {
    const r = c.radar;
    const l = c.lidar;
    const spread = (a) => (a ? fmt(1e3 * Math.hypot(a.spread_m[0], a.spread_m[1]), 1) : '—');
    const resid = res.get(c.position + ':' + c.tag);
    const usable = r && l;
    const stateText = c.excluded ? 'excluded' : (usable ? 'in use' : (c.unmatched || 'incomplete'));
    const action = el('button', {
      type: 'button',
      'aria-label': (c.excluded ? 'Include' : 'Exclude') + ' position ' + c.position + ' tag ' + c.tag,
      'data-position': String(c.position), 'data-tag': String(c.tag),
    }, c.excluded ? 'Include' : 'Exclude');
    action.addEventListener('click', async () => {
      action.disabled = true;
      try {
        await setExcluded(c, !c.excluded);
      } catch (e) {
        showError('correspondence', e);
        action.disabled = false;
      }
    });
    return el('tr', { class: c.excluded ? 'excluded' : '', 'data-position': String(c.position) },
      el('td', { class: 'num' }, c.position),
      el('td', { class: 'num' }, c.tag),
      el('td', { class: 'num' }, r ? r.found + ' / ' + r.frames : '—'),
      el('td', { class: 'num' }, spread(r)),
      el('td', { class: 'num' }, l ? l.found + ' / ' + l.frames : '—'),
      el('td', { class: 'num' }, spread(l)),
      el('td', { class: 'num' }, resid === undefined ? '—' : fmt(resid * 1e3, 1)),
      el('td', {}, stateText),
      el('td', {}, action));
  });
  // Rebuilt only when something shown changed, and the focused button's successor takes the
  // focus: a keyboard user's place survives the events arriving meanwhile.
  const signature = JSON.stringify([state.correspondences, [...res.entries()]]);
  const body = $('correspondences').querySelector('tbody');
  if (body.dataset.signature === signature) return;
  const focused = document.activeElement;
  const key = focused && focused.dataset && focused.dataset.position !== undefined
    ? [focused.dataset.position, focused.dataset.tag] : null;
  body.replaceChildren(...rows);
  body.dataset.signature = signature;
  if (key) {
    const again = body.querySelector('button[data-position="' + key[0] + '"][data-tag="' + key[1] + '"]');
    if (again) again.focus();
  }
}

function drawCoverage() {
  const c = state.coverage;
  if (!c) return;
  const at = (band, side) => c.sectors.find((s) => s.band === band && s.side === side);
  const next = c.next ? c.next.label : null;
  const rows = ['far', 'mid', 'near'].map((band) => el('tr', {},
    el('th', { scope: 'row' }, band),
    ...['left', 'centre', 'right'].map((side) => {
      const s = at(band, side);
      const cls = s.label === next ? 'next' : '';
      return el('td', { class: cls, title: s.label }, s.count + (cls ? ' ← next' : ''));
    })));
  const head = el('tr', {}, el('td', {}), ...['left', 'centre', 'right'].map((s) => el('th', { scope: 'col' }, s)));
  $('coverage').querySelector('tbody').replaceChildren(head, ...rows);
  const side = (y) => (Math.abs(y) < 0.05 ? 'straight' : fmt(Math.abs(y), 1) + ' m ' + (y > 0 ? 'left' : 'right'));
  $('next').textContent = c.next
    ? 'Place the tag here next: ' + c.next.label + ', about ' + fmt(c.next.centre_xy_m[0], 1)
      + ' m ahead of the radar and ' + side(c.next.centre_xy_m[1]) + '.'
    : 'Every sector holds two positions or more (' + c.positions + ' in use).';
}

function drawVerdict() {
  const s = state.solution;
  const body = $('checks').querySelector('tbody');
  if (!s) {
    $('verdict').textContent = 'Not solved yet.';
    $('verdict').className = '';
    body.replaceChildren();
    return;
  }
  const v = s.verdict;
  $('verdict').textContent = (v.pass ? 'PASS' : 'FAIL') + ' · solution ' + s.solution_id + ' · x '
    + fmt(s.x_m, 3) + ' m, y ' + fmt(s.y_m, 3) + ' m, yaw ' + fmt(s.yaw_rad * 180 / Math.PI, 3)
    + '° · RMSE ' + fmt(s.rmse_m * 1e3, 1) + ' mm over ' + s.positions.length + ' pairs';
  $('verdict').className = v.pass ? 'pass' : 'fail';
  // SI on the wire; millimetres and degrees for the person reading.
  const shown = (name, v) => {
    if (v === null || v === undefined) return 'not computed';
    if (name.endsWith('_rad')) return (v * 180 / Math.PI).toFixed(4) + '°';
    if (name.endsWith('_m')) return (v * 1e3).toFixed(2) + ' mm';
    return String(Math.round(v * 1e6) / 1e6);
  };
  body.replaceChildren(...v.checks.map((c) => el('tr', {},
    el('td', {}, c.name),
    el('td', { class: 'num' }, shown(c.name, c.value)),
    el('td', { class: 'num' }, shown(c.name, c.limit)),
    el('td', { class: c.pass ? 'pass' : 'fail' }, c.pass ? 'pass' : 'fail'))));
}

/// Viridis, from five stops: a dark-to-bright scale that reads in grey too.
function colour(t) {
  const stops = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]];
  const x = Math.min(Math.max(t, 0), 1) * (stops.length - 1);
  const i = Math.min(Math.floor(x), stops.length - 2);
  const f = x - i;
  const c = stops[i].map((v, k) => Math.round(v + f * (stops[i + 1][k] - v)));
  return 'rgb(' + c.join(',') + ')';
}

function drawHeatmap() {
  const canvas = $('heatmap');
  const g = canvas.getContext('2d');
  const m = state.map;
  g.clearRect(0, 0, canvas.width, canvas.height);
  if (!m) {
    $('heatmap-caption').textContent = 'No region map for the latest radar frame.';
    return;
  }
  const pad = { l: 62, r: 12, t: 12, b: 40 };
  const w = canvas.width - pad.l - pad.r;
  const h = canvas.height - pad.t - pad.b;
  const rows = m.beat_hz.length;
  const cols = m.doppler_hz.length;
  const cw = w / cols;
  const rh = h / rows;
  let hi = 0;
  m.power_db.forEach((r) => r.forEach((v) => { hi = Math.max(hi, v); }));
  const top = Math.max(hi, 10);
  // Range up (row 0, the lowest beat, at the bottom), Doppler to the right.
  const yOf = (row) => pad.t + h - (row + 1) * rh;
  for (let r = 0; r < rows; r++) {
    for (let k = 0; k < cols; k++) {
      g.fillStyle = colour(m.power_db[r][k] / top);
      g.fillRect(pad.l + k * cw, yOf(r), Math.ceil(cw), Math.ceil(rh));
    }
  }
  const colOf = (hz) => {
    const d = m.doppler_hz;
    const step = cols > 1 ? (d[cols - 1] - d[0]) / (cols - 1) : 1;
    return pad.l + ((hz - d[0]) / step + 0.5) * cw;
  };
  const rowsIn = (lo, hi2) => {
    const idx = m.beat_hz.map((b, i) => [b, i]).filter(([b]) => b >= lo && b <= hi2).map(([, i]) => i);
    return idx.length ? [Math.min(...idx), Math.max(...idx)] : null;
  };
  // The search region: the upper harmonic's band in each searched Doppler interval.
  const band = rowsIn(m.search.beat_hz[0], m.search.beat_hz[1]);
  g.strokeStyle = '#ffffff';
  g.lineWidth = 2;
  g.setLineDash([6, 3]);
  if (band) {
    for (const [lo, hi2] of m.search.doppler_hz) {
      const x0 = Math.max(colOf(lo), pad.l);
      const x1 = Math.min(colOf(hi2), pad.l + w);
      if (x1 > x0) g.strokeRect(x0, yOf(band[1]), x1 - x0, (band[1] - band[0] + 1) * rh);
    }
  }
  g.setLineDash([]);
  const nearestRow = (beat) => m.beat_hz.reduce((best, b, i) =>
    (Math.abs(b - beat) < Math.abs(m.beat_hz[best] - beat) ? i : best), 0);
  for (const mark of m.harmonics) {
    const x = colOf(mark.doppler_hz);
    const y = yOf(nearestRow(mark.beat_hz)) + rh / 2;
    g.strokeStyle = mark.harmonic === 'upper' ? '#ff2d55' : '#ffffff';
    g.lineWidth = 2.5;
    g.beginPath();
    g.arc(x, y, 7, 0, 2 * Math.PI);
    g.stroke();
    g.fillStyle = '#000000';
    g.fillRect(x + 9, y - 9, 44, 16);
    g.fillStyle = '#ffffff';
    g.font = '12px system-ui, sans-serif';
    g.fillText(mark.harmonic, x + 11, y + 3);
  }
  g.fillStyle = '#111111';
  g.font = '12px system-ui, sans-serif';
  const d = m.doppler_hz;
  for (const f of [d[0], d[Math.floor(cols / 2)], d[cols - 1]]) {
    g.fillText((f / 1e3).toFixed(1), colOf(f) - 12, pad.t + h + 16);
  }
  g.fillText('Doppler (kHz)', pad.l + w / 2 - 40, pad.t + h + 32);
  g.textAlign = 'right';
  for (const r of [0, Math.floor(rows / 2), rows - 1]) {
    g.fillText(m.range_m[r].toFixed(1), pad.l - 4, yOf(r) + rh / 2 + 4);
  }
  g.textAlign = 'left';
  g.save();
  g.translate(14, pad.t + h / 2 + 80);
  g.rotate(-Math.PI / 2);
  g.fillText('range as upper harmonic (m)', 0, 0);
  g.restore();
  const up = m.harmonics.find((x) => x.harmonic === 'upper');
  const text = 'Detection ' + state.latestRadar + ', tag ' + m.tag + ' (' + fmt(m.modulation_hz / 1e3, 1)
    + ' kHz): ' + (up ? 'upper harmonic found at ' + fmt(up.power_db, 1) + ' dB above the map\'s median'
      + (m.harmonics.length > 1 ? ', lower harmonic found' : ', no lower harmonic')
      : 'not found') + '. Dashed: the search region; colour: 0 to ' + fmt(top, 0) + ' dB above the median.';
  $('heatmap-caption').textContent = text;
  canvas.setAttribute('aria-label', text);
  canvas.dataset.drawn = String(state.latestRadar);
}

/// A 1-2-5 step at least `x`.
function niceStep(x) {
  const p = Math.pow(10, Math.floor(Math.log10(x)));
  for (const k of [1, 2, 5, 10]) if (k * p >= x) return k * p;
  return 10 * p;
}

function drawPositions() {
  const canvas = $('positions');
  const g = canvas.getContext('2d');
  g.clearRect(0, 0, canvas.width, canvas.height);
  const s = state.solution;
  const m = s ? s.matrix : null;
  const toLidar = (p) => [m[0][0] * p.x_m + m[0][1] * p.y_m + m[0][2], m[1][0] * p.x_m + m[1][1] * p.y_m + m[1][2]];
  const pts = state.correspondences.map((c) => ({
    c,
    lidar: c.lidar ? [c.lidar.x_m, c.lidar.y_m] : null,
    radar: c.radar && m ? toLidar(c.radar) : null,
  }));
  const all = pts.flatMap((p) => [p.lidar, p.radar].filter(Boolean)).concat([[0, 0]]);
  if (all.length === 1) {
    $('positions-caption').textContent = 'No positions yet.';
    return;
  }
  // x forward is up the page, y left is to the left: the view from above the vehicle.
  const xs = all.map((p) => p[0]);
  const ys = all.map((p) => p[1]);
  const span = Math.max(Math.max(...xs) - Math.min(...xs), Math.max(...ys) - Math.min(...ys), 2) * 1.15;
  const cx = (Math.max(...xs) + Math.min(...xs)) / 2;
  const cy = (Math.max(...ys) + Math.min(...ys)) / 2;
  const size = Math.min(canvas.width, canvas.height) - 40;
  const k = size / span;
  const sx = (p) => canvas.width / 2 - (p[1] - cy) * k;
  const sy = (p) => canvas.height / 2 - (p[0] - cx) * k;
  const grid = niceStep(span / 8);
  g.strokeStyle = '#dddddd';
  g.lineWidth = 1;
  for (let v = Math.floor((cx - span) / grid) * grid; v <= cx + span; v += grid) {
    g.beginPath(); g.moveTo(0, sy([v, 0])); g.lineTo(canvas.width, sy([v, 0])); g.stroke();
  }
  for (let v = Math.floor((cy - span) / grid) * grid; v <= cy + span; v += grid) {
    g.beginPath(); g.moveTo(sx([0, v]), 0); g.lineTo(sx([0, v]), canvas.height); g.stroke();
  }
  g.fillStyle = '#111111';
  g.font = '12px system-ui, sans-serif';
  g.fillText('LiDAR', sx([0, 0]) + 6, sy([0, 0]) - 6);
  g.beginPath(); g.moveTo(sx([0, 0]), sy([0, 0])); g.lineTo(sx([grid, 0]), sy([grid, 0])); g.stroke();
  g.fillRect(sx([0, 0]) - 3, sy([0, 0]) - 3, 6, 6);
  // Residual arrows magnified so that the largest is a tenth of the view, by a 1-2-5 factor.
  const res = pts.filter((p) => p.lidar && p.radar)
    .map((p) => Math.hypot(p.radar[0] - p.lidar[0], p.radar[1] - p.lidar[1]));
  const worst = Math.max(0, ...res);
  const gain = worst > 0 ? niceStep(span / 10 / worst) / 2 : 1;
  let drawn = 0;
  for (const p of pts) {
    const faded = p.c.excluded;
    if (p.lidar) {
      g.fillStyle = faded ? '#9a9a9a' : '#0047ab';
      g.beginPath(); g.arc(sx(p.lidar), sy(p.lidar), 5, 0, 2 * Math.PI); g.fill();
      g.fillStyle = '#111111';
      g.fillText(p.c.position + (p.c.tag ? '/' + p.c.tag : ''), sx(p.lidar) + 7, sy(p.lidar) + 14);
      drawn++;
    }
    if (p.lidar && p.radar) {
      const tip = [p.lidar[0] + gain * (p.radar[0] - p.lidar[0]), p.lidar[1] + gain * (p.radar[1] - p.lidar[1])];
      g.strokeStyle = faded ? '#9a9a9a' : '#a4000f';
      g.lineWidth = 2;
      g.beginPath(); g.moveTo(sx(p.lidar), sy(p.lidar)); g.lineTo(sx(tip), sy(tip)); g.stroke();
      const a = Math.atan2(sy(tip) - sy(p.lidar), sx(tip) - sx(p.lidar));
      g.beginPath();
      g.moveTo(sx(tip), sy(tip));
      g.lineTo(sx(tip) - 8 * Math.cos(a - 0.4), sy(tip) - 8 * Math.sin(a - 0.4));
      g.lineTo(sx(tip) - 8 * Math.cos(a + 0.4), sy(tip) - 8 * Math.sin(a + 0.4));
      g.closePath();
      g.fillStyle = g.strokeStyle;
      g.fill();
    }
  }
  g.fillStyle = '#111111';
  g.fillText('grid ' + grid + ' m', 8, canvas.height - 10);
  const caption = drawn + ' LiDAR positions (blue)' + (m
    ? '; red arrows: from each to its radar position through solution ' + s.solution_id
      + ', magnified ×' + gain + ' (largest ' + fmt(worst * 1e3, 1) + ' mm)'
    : '; radar positions appear once solved') + '. Forward is up, left is left.';
  $('positions-caption').textContent = caption;
  canvas.setAttribute('aria-label', caption);
  canvas.dataset.points = String(drawn);
  canvas.dataset.arrows = String(m ? res.length : 0);
}

document.addEventListener('DOMContentLoaded', () => {
  if (document.body.dataset.page === 'index') indexPage();
  else sessionPage();
});
