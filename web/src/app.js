// The HairNet page: pick a portrait, reconstruct, look at the strands in 3D, download them,
// blend hairstyles through their latent codes.
//
// One reconstruction is one POST /reconstruct with format=glb&bust=true: the GLB is what
// the 3D view loads (binary positions, no JSON parsing: at 30K strands the JSON answer is
// about 75 MB of text, the GLB 73 MB of float32 that three.js uses as is), its headers carry
// the stage timings (Server-Timing) and the latent code (X-Latent). With "Show the
// orientation image" on, a second, tiny JSON request (strands=1, debug=true) fetches the
// preprocessing images after the 3D view is up. Blending sends the stored latents to
// POST /interpolate (format=glb), one request in flight, always for the latest slider value.
//
// After each reconstruction a second JSON request (debug=true, at least 1,000 strands, so
// the pictures show hair) fetches the debug PNGs: the preprocessing images, and the answer's
// strands drawn over the photo for the "Strands over the photo" toggle (the service's
// `strands_over_photo`, else `strands_over_input`, else its older `overlay`). The mask editor
// (mask-editor.js) starts from the automatic mask (debug PNG `mask`) or from nothing; with
// "Send this mask" on, the painted mask goes as the `mask` file of the next reconstruction.

import { Api, ApiError, parseLatentHeader, parseServerTiming } from './api.js';
import { MaskEditor } from './mask-editor.js';
import { Viewer, webglAvailable } from './viewer.js';

const $ = (sel) => document.querySelector(sel);
const api = new Api('');
const MAX_TRAY = 8;
const SLOT = ['A', 'B', 'C', 'D'];
const DENSITY_HELP = {
  1000: 'About 1,000 strands (a 32×32 scalp grid): fastest.',
  9000: 'About 9,000 strands (96×96): denser, a few MB to download.',
  30000: 'About 30,000 strands (173×173), the paper\'s densest: around 70 MB.',
};
const STAGE_NAMES = {
  upload: 'Upload',
  preprocess: 'Preprocess',
  queue: 'Queue',
  encoder: 'Encoder',
  decoder: 'Decoder',
  upsample: 'Density upsampling',
  strand_decoder: 'Strand decoder',
  model: 'Network',
  fit: 'Fit to the photo',
  reconstruct: 'Refine strands',
  export: 'Export',
  total: 'Server total',
  download: 'Download',
  build: 'Build 3D view',
};

const state = {
  image: null, // File
  mask: null, // File
  modelInfo: null,
  busy: false,
  current: null, // what the 3D view shows: { kind, request, glb, label }
  tray: [], // { id, label, thumb (object URL of the portrait), latent, mirrorLatent }
  selected: [], // tray ids, in slot order
  nextId: 1,
  blend: { inFlight: false, dirty: false, controller: null },
  debugImages: null, // name → base64 PNG, of the last reconstruction
  debugFor: null, // the File those images were made from
  debugToken: 0, // newer debug requests win
  autoMask: null, // { image: File, b64 }: the automatic mask of a photo (asked without a mask)
};

let viewer = null;
let maskEditor = null;

// The debug request's strand count: at least 1,000 so that the strands over the photo show
// hair, at most 9,000 (a 30K JSON answer is about 75 MB of text, only for pictures).
const debugStrands = (n) => Math.max(1000, Math.min(n, 9000));
// what the "Strands over the photo" toggle shows, best first
const OVER_PHOTO = ['strands_over_photo', 'strands_over_input', 'overlay'];

// ─────────────────────────────────────────────────────────────── helpers
const fmtMs = (ms) => (ms >= 1000 ? `${(ms / 1000).toFixed(2)} s` : `${ms < 10 ? ms.toFixed(1) : Math.round(ms)} ms`);
const fmtBytes = (b) => (b >= 1e6 ? `${(b / 1e6).toFixed(1)} MB` : `${Math.max(1, Math.round(b / 1e3))} kB`);
const fmtInt = (n) => n.toLocaleString('en-US');

function setBodyState(s) {
  document.body.dataset.state = s;
}

function strandsChoice() {
  return Number(document.querySelector('input[name="strands"]:checked').value);
}

function showError(err, { onRetry = null } = {}) {
  const box = $('#error');
  if (!err) {
    box.hidden = true;
    return;
  }
  const e = err instanceof ApiError ? err : new ApiError(-1, 'client', err.message || String(err));
  const words = e.status === -1 ? { title: 'Something went wrong in the page', body: e.message } : e.plain;
  $('#error-title').textContent = words.title;
  $('#error-body').textContent = words.body;
  $('#error-detail').textContent = e.status > 0 ? `HTTP ${e.status} · ${e.code}: ${e.message}` : `${e.code}: ${e.message}`;
  const retry = $('#retry');
  retry.hidden = !(onRetry && (e.retryable || e.status >= 500));
  retry.onclick = onRetry ? () => { showError(null); onRetry(); } : null;
  box.hidden = false;
  box.dataset.code = e.code;
}

// ─────────────────────────────────────────────────────────────── service status
async function watchService() {
  const el = $('#service-status');
  const text = el.querySelector('.text');
  let delay = 2000;
  for (;;) {
    try {
      const r = await api.ready();
      if (r.status === 'ready') {
        el.dataset.state = 'ready';
        text.textContent = `Ready · model ${r.model_version}`;
        loadModelInfo();
        return;
      }
      el.dataset.state = 'loading';
      text.textContent = r.status === 'draining' ? 'Restarting…' : 'Loading the model…';
    } catch {
      el.dataset.state = 'down';
      text.textContent = 'Service unreachable';
    }
    await new Promise((res) => setTimeout(res, delay));
    delay = Math.min(delay * 1.5, 10000);
  }
}

async function loadModelInfo() {
  try {
    const info = await api.model();
    state.modelInfo = info;
    $('#model-info').textContent = `model ${info.name} ${info.version} (${info.precision})`;
    for (const input of document.querySelectorAll('input[name="strands"]')) {
      const tooMany = Number(input.value) > info.max_strands;
      input.disabled = tooMany;
      input.nextElementSibling.title = tooMany ? `This server allows at most ${fmtInt(info.max_strands)} strands` : '';
    }
  } catch (e) {
    if (e instanceof ApiError && e.status === 401) {
      $('#model-info').textContent = 'model: API key needed (Options)';
    }
  }
}

// ─────────────────────────────────────────────────────────────── file inputs
function setImage(file) {
  if (!file) return;
  if (file.type && !file.type.startsWith('image/')) {
    showError(new ApiError(415, 'not_an_image', `${file.name} is ${file.type}, not an image`));
    return;
  }
  showError(null);
  state.image = file;
  const img = $('#preview');
  if (img.src) URL.revokeObjectURL(img.src);
  img.src = URL.createObjectURL(file);
  img.alt = `Chosen portrait: ${file.name}`;
  img.hidden = false;
  $('#drop').dataset.state = 'chosen';
  $('#drop-title').textContent = 'Portrait chosen';
  $('#drop-sub').textContent = 'Drop or click to pick another';
  $('#image-name').textContent = `${file.name} · ${fmtBytes(file.size)}`;
  $('#go').disabled = state.busy;
  state.debugFor = null; // the strands over the photo and the automatic mask are of another photo
  updateOverPhoto();
  openMaskEditor(file);
}

function setupInputs() {
  const drop = $('#drop');
  const input = $('#image');
  input.addEventListener('change', () => setImage(input.files[0]));
  for (const ev of ['dragenter', 'dragover']) {
    drop.addEventListener(ev, (e) => { e.preventDefault(); drop.classList.add('over'); });
  }
  for (const ev of ['dragleave', 'drop']) {
    drop.addEventListener(ev, () => drop.classList.remove('over'));
  }
  drop.addEventListener('drop', (e) => {
    e.preventDefault();
    const file = [...(e.dataTransfer?.files || [])][0];
    setImage(file);
  });
  // a file dropped anywhere else must not make the browser navigate away from the page
  window.addEventListener('dragover', (e) => e.preventDefault());
  window.addEventListener('drop', (e) => {
    e.preventDefault();
    const file = [...(e.dataTransfer?.files || [])][0];
    if (file) setImage(file);
  });

  const mask = $('#mask');
  mask.addEventListener('change', () => {
    state.mask = mask.files[0] || null;
    $('#mask-clear').hidden = !state.mask;
    if (state.mask) { // a chosen file is what goes, until the user paints again
      $('#mask-use').checked = false;
      $('#mask-status').textContent = `The file ${state.mask.name} is sent as the mask.`;
    }
  });
  $('#mask-clear').addEventListener('click', () => {
    mask.value = '';
    state.mask = null;
    $('#mask-clear').hidden = true;
  });

  for (const r of document.querySelectorAll('input[name="strands"]')) {
    r.addEventListener('change', () => { $('#density-help').textContent = DENSITY_HELP[strandsChoice()]; });
  }
  const key = $('#api-key');
  key.value = sessionStorage.getItem('hairnet-api-key') || '';
  api.apiKey = key.value;
  key.addEventListener('change', () => {
    api.apiKey = key.value.trim();
    sessionStorage.setItem('hairnet-api-key', api.apiKey);
    loadModelInfo();
  });

  $('#form').addEventListener('submit', (e) => {
    e.preventDefault();
    if (!state.image) {
      showError(new ApiError(-1, 'client', 'Choose a portrait first.'));
      return;
    }
    reconstruct();
  });
}

// ─────────────────────────────────────────────────────────────── progress
const progress = {
  t0: 0,
  timer: null,
  marks: {},
  start() {
    this.t0 = performance.now();
    this.marks = { start: this.t0 };
    $('#progress').hidden = false;
    for (const li of document.querySelectorAll('#steps li')) li.dataset.status = '';
    this.step('upload');
    this.set(2);
    clearInterval(this.timer);
    this.timer = setInterval(() => this.tick(), 100);
  },
  step(name) {
    let reached = false;
    for (const li of document.querySelectorAll('#steps li')) {
      if (li.dataset.step === name) {
        li.dataset.status = 'active';
        li.setAttribute('aria-current', 'step');
        reached = true;
      } else {
        li.removeAttribute('aria-current');
        li.dataset.status = reached ? '' : 'done';
      }
    }
    this.current = name;
    this.marks[name] = performance.now();
    this.tick();
  },
  set(pct, indeterminate = false) {
    const bar = $('#bar');
    bar.classList.toggle('indeterminate', indeterminate);
    if (indeterminate) bar.removeAttribute('aria-valuenow');
    else bar.setAttribute('aria-valuenow', String(Math.round(pct)));
    bar.firstElementChild.style.width = `${pct}%`;
  },
  onXhr(ev) {
    if (ev.phase === 'upload') {
      if (this.current !== 'upload') this.step('upload');
      if (ev.total) this.set(2 + 28 * (ev.loaded / ev.total));
    } else if (ev.phase === 'server') {
      if (this.current !== 'server') this.step('server');
      this.set(30, true);
    } else if (ev.phase === 'download') {
      if (this.current !== 'download') this.step('download');
      this.set(ev.total ? 60 + 35 * (ev.loaded / ev.total) : 80);
    }
  },
  tick() {
    const s = ((performance.now() - this.t0) / 1000).toFixed(1);
    const words = {
      upload: 'Uploading the portrait',
      server: 'Finding the hair and running the network',
      download: 'Receiving the strands',
      build: 'Building the 3D view',
    }[this.current] || '';
    $('#progress-text').textContent = `${words}… ${s} s`;
  },
  done(ok) {
    clearInterval(this.timer);
    for (const li of document.querySelectorAll('#steps li')) {
      li.removeAttribute('aria-current');
      li.dataset.status = ok ? 'done' : (li.dataset.status === 'active' ? 'failed' : li.dataset.status);
    }
    this.set(ok ? 100 : 0);
    const s = ((performance.now() - this.t0) / 1000).toFixed(2);
    $('#progress-text').textContent = ok ? `Done in ${s} s` : 'Stopped';
  },
  // client-side phases in ms, from the marks
  clientTimings() {
    const m = this.marks;
    const out = {};
    if (m.server) out.upload = m.server - m.start;
    if (m.download && m.server) out.roundtrip = m.download - m.server;
    if (m.build && m.download) out.download = m.build - m.download;
    if (m.end && m.build) out.build = m.end - m.build;
    return out;
  },
};

function showTimings(server, client, of = '') {
  $('#timings-of').textContent = of ? `· ${of}` : '';
  const list = $('#timing-list');
  list.replaceChildren();
  const rows = [];
  if (client.upload !== undefined) rows.push(['upload', client.upload, 'client']);
  for (const [k, v] of Object.entries(server)) {
    if (k === 'total') continue;
    rows.push([k, v, k.includes('.') ? 'sub' : 'server']);
  }
  if (server.total !== undefined) rows.push(['total', server.total, 'sum']);
  if (client.download !== undefined) rows.push(['download', client.download, 'client']);
  if (client.build !== undefined) rows.push(['build', client.build, 'client']);
  const max = Math.max(1, ...rows.filter((r) => r[2] !== 'sum').map((r) => r[1]));
  for (const [k, v, kind] of rows) {
    const dt = document.createElement('dt');
    const sub = k.includes('.') ? k.split('.').slice(1).join('.').replace(/_/g, ' ') : null;
    dt.textContent = sub ? `· ${sub}` : (STAGE_NAMES[k] || k.replace(/_/g, ' '));
    dt.className = kind;
    const dd = document.createElement('dd');
    dd.className = kind;
    const bar = document.createElement('span');
    bar.className = 'tbar';
    bar.style.width = kind === 'sum' ? '0' : `${Math.max(1.5, (100 * v) / max)}%`;
    bar.setAttribute('aria-hidden', 'true');
    const val = document.createElement('span');
    val.className = 'tval';
    val.textContent = fmtMs(v);
    dd.append(bar, val);
    list.append(dt, dd);
  }
  $('#timings').hidden = rows.length === 0;
}

// ─────────────────────────────────────────────────────────────── reconstruct
function busy(on) {
  state.busy = on;
  setBodyState(on ? 'busy' : 'idle');
  $('#go').disabled = on || !state.image;
  $('#go').setAttribute('aria-busy', String(on));
  $('#go .label').textContent = on ? 'Reconstructing…' : 'Reconstruct';
  $('#viewer-busy').hidden = !on;
  $('#mask-run').disabled = on || !maskEditor?.photo;
}

async function reconstruct(attempt = 0) {
  if (state.busy) return;
  showError(null);
  busy(true);
  progress.start();
  const painted = maskEditor && $('#mask-use').checked && !$('#orientation-input').checked;
  const request = {
    image: state.image,
    mask: painted ? await maskEditor.toFile() : state.mask,
    strands: strandsChoice(),
    refine: $('#refine').checked,
    fit: $('#fit').checked,
    input: $('#orientation-input').checked ? 'orientation' : 'photo',
  };
  let res;
  try {
    res = await api.reconstruct({ ...request, format: 'glb', bust: true, debug: false },
      { onProgress: (ev) => progress.onXhr(ev) });
    progress.step('build');
    const info = viewer
      ? await viewer.showGlb(res.data, { frame: !viewer.hair })
      : { strands: Number(res.headers('X-Strand-Count')), pointsPerStrand: Number(res.headers('X-Points-Per-Strand')), bytes: res.data.byteLength };
    progress.marks.end = performance.now();
    progress.done(true);
    const server = parseServerTiming(res.headers('Server-Timing'));
    const label = request.image.name.replace(/\.[a-z0-9]+$/i, '') || 'portrait';
    showTimings(server, progress.clientTimings(), label);
    const latent = parseLatentHeader(res.headers('X-Latent'));
    const mirrorLatent = parseLatentHeader(res.headers('X-Mirror-Latent')); // mirror-averaged answers
    state.current = { kind: 'reconstruct', request, glb: res.data, label };
    showStats(info, label);
    enableDownloads(true);
    if (latent) addToTray(label, latent, mirrorLatent, request.image);
    setBodyState('ready');
  } catch (e) {
    progress.done(false);
    busy(false);
    if (e.name === 'AbortError') return;
    setBodyState('error');
    // busy: retry by itself (twice) after the Retry-After the service asks for
    if (e instanceof ApiError && e.status === 503 && attempt < 2) {
      const wait = Math.min(e.retryAfter || 2, 15);
      showError(e, { onRetry: () => reconstruct(0) });
      $('#error-body').textContent = `The service is busy. Retrying in ${wait} s…`;
      setTimeout(() => { if (!state.busy) { showError(null); reconstruct(attempt + 1); } }, wait * 1000);
      return;
    }
    showError(e, { onRetry: () => reconstruct(0) });
    return;
  }
  busy(false);
  setBodyState('ready');
  loadDebugImages(request);
}

async function loadDebugImages(request) {
  const token = ++state.debugToken;
  const caption = $('#debug-caption');
  const show = $('#debug').checked;
  if (show) caption.textContent = 'Loading the preprocessing images…';
  $('#over-photo-status').textContent = 'Drawing the strands over the photo…';
  try {
    const { data } = await api.reconstruct({
      ...request, strands: debugStrands(request.strands), format: 'json', debug: true,
    });
    if (token !== state.debugToken) return; // a newer reconstruction asked meanwhile
    state.debugImages = Object.fromEntries(Object.entries(data.debug || {}).filter(([, v]) => v));
    state.debugFor = request.image;
    if (!request.mask && request.input === 'photo' && state.debugImages.mask) {
      state.autoMask = { image: request.image, b64: state.debugImages.mask };
    }
    if (show) renderTabs();
    updateOverPhoto();
  } catch (e) {
    if (token !== state.debugToken) return;
    if (show) caption.textContent = e instanceof ApiError ? `No preprocessing images: ${e.plain.body}` : 'No preprocessing images.';
    $('#over-photo-status').textContent = 'No strands over the photo';
  }
}

// ─────────────────────────────────────────────────────────────── strands over the photo
function overPhotoKey() {
  if (!state.debugImages || state.debugFor !== state.image) return null;
  return OVER_PHOTO.find((k) => state.debugImages[k]) || null;
}

function updateOverPhoto() {
  const toggle = $('#over-photo');
  const key = overPhotoKey();
  toggle.disabled = !key;
  if (!key) toggle.checked = false;
  const status = $('#over-photo-status');
  if (key === 'overlay') status.textContent = '(this server sends only the pose overlay)';
  else if (!key && !state.debugToken) status.textContent = '';
  else if (key) status.textContent = '';
  const view = $('#photo-view');
  view.hidden = !(key && toggle.checked);
  if (view.hidden) return;
  const img = $('#photo-view-img');
  img.src = `data:image/png;base64,${state.debugImages[key]}`;
  img.dataset.key = key;
  const what = {
    strands_over_photo: 'The strands of the answer drawn over the photo, as the estimated camera sees them.',
    strands_over_input: 'The strands of the answer drawn over the network\'s input view.',
    overlay: 'Face landmarks, head pose and the fitted bust over the photo (this server draws no strands).',
  }[key];
  img.alt = what;
  $('#photo-view-caption').textContent = what;
}

// ─────────────────────────────────────────────────────────────── mask editor
function b64Blob(b64, type = 'image/png') {
  const bin = atob(b64);
  const bytes = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
  return new Blob([bytes], { type });
}

async function openMaskEditor(file) {
  if (!maskEditor) return;
  $('#mask-editor').hidden = false;
  $('#mask-use').checked = false;
  $('#mask-status').textContent = '';
  try {
    await maskEditor.setPhoto(file);
  } catch {
    $('#mask-status').textContent = 'This browser cannot open the photo for painting.';
  }
  $('#mask-auto').disabled = false;
}

function maskChanged(ed) {
  $('#mask-undo').disabled = ed.undoStack.length === 0;
  $('#mask-clear-all').disabled = !ed.photo;
  $('#mask-use').disabled = !ed.photo;
  $('#mask-run').disabled = !ed.photo || state.busy;
  if (ed.edits > 0 && ed.photo) $('#mask-use').checked = true; // painting means: use it
  const n = ed.photo ? ed.hairPixels() : 0;
  if (ed.photo) {
    const pct = (100 * n) / (ed.width * ed.height);
    $('#mask-status').textContent = n ? `${pct < 1 ? pct.toFixed(2) : pct.toFixed(1)} % of the photo is hair` : 'The mask is empty: paint the hair';
  }
}

async function startFromAutomaticMask() {
  const status = $('#mask-status');
  const image = state.image;
  let b64 = state.autoMask?.image === image ? state.autoMask.b64 : null;
  if (!b64) {
    status.textContent = 'Finding the hair…';
    $('#mask-auto').disabled = true;
    try {
      const { data } = await api.reconstruct({ image, strands: 1, refine: false, format: 'json', debug: true });
      b64 = data.debug?.mask;
      if (b64) state.autoMask = { image, b64 };
    } catch (e) {
      status.textContent = e instanceof ApiError ? `No automatic mask: ${e.plain.title}` : 'No automatic mask.';
      return;
    } finally {
      $('#mask-auto').disabled = false;
    }
  }
  if (state.image !== image) return; // another photo was chosen meanwhile
  if (!b64) { status.textContent = 'The service sent no mask.'; return; }
  await maskEditor.load(b64Blob(b64));
}

function setupMaskEditor() {
  maskEditor = new MaskEditor($('#mask-canvas'), { onChange: maskChanged });
  const brush = $('#mask-brush');
  const setBrush = (v) => {
    brush.value = String(Math.min(Number(brush.max), Math.max(Number(brush.min), v)));
    maskEditor.brush = Number(brush.value);
    $('#mask-brush-out').textContent = `${brush.value} px`;
    maskEditor.render();
  };
  brush.addEventListener('input', () => setBrush(Number(brush.value)));
  const setMode = (m) => {
    maskEditor.mode = m;
    $(m === 'erase' ? '#mm-erase' : '#mm-add').checked = true;
    maskEditor.render();
  };
  for (const r of document.querySelectorAll('input[name="mask-mode"]')) {
    r.addEventListener('change', () => setMode(r.value));
  }
  $('#mask-undo').addEventListener('click', () => maskEditor.undo());
  $('#mask-clear-all').addEventListener('click', () => maskEditor.clear());
  $('#mask-auto').addEventListener('click', startFromAutomaticMask);
  $('#mask-run').addEventListener('click', () => {
    $('#mask-use').checked = true;
    reconstruct();
  });
  $('#mask-canvas').addEventListener('keydown', (e) => {
    if ((e.ctrlKey || e.metaKey) && e.key.toLowerCase() === 'z') { e.preventDefault(); maskEditor.undo(); }
    else if (e.key === 'e' || e.key === 'E') { e.preventDefault(); setMode(maskEditor.mode === 'erase' ? 'add' : 'erase'); }
    else if (e.key === '[') { e.preventDefault(); setBrush(maskEditor.brush - 4); }
    else if (e.key === ']') { e.preventDefault(); setBrush(maskEditor.brush + 4); }
  });
  $('#mask-canvas').addEventListener('pointerleave', () => { maskEditor.cursor = null; maskEditor.render(); });
}

// The service's debug PNGs, in the order worth looking at; unknown ones follow.
const DEBUG_VIEWS = {
  orientation: ['Orientation', 'Hair direction as colour (hue = angle) and the bust as label: what the network sees.'],
  overlay: ['Overlay', 'Face landmarks, head pose and the fitted bust over the photo.'],
  strands: ['Directions', 'The estimated 2D hair directions drawn as short strokes.'],
  strands_over_photo: ['Strands · photo', 'The answer\'s strands drawn over the photo, as the estimated camera sees them.'],
  strands_over_input: ['Strands · input', 'The answer\'s strands drawn over the network\'s input view.'],
  mask: ['Mask', 'The hair mask at the photo\'s own resolution.'],
  orientation_bgr8: ['Tool PNG', 'The 256×256 input as the official HairNet tools store it (blue, green = direction, red = label).'],
};

function renderTabs() {
  const tabs = $('#tabs');
  tabs.replaceChildren();
  const keys = Object.keys(state.debugImages || {});
  keys.sort((a, b) => (a in DEBUG_VIEWS ? Object.keys(DEBUG_VIEWS).indexOf(a) : 99) - (b in DEBUG_VIEWS ? Object.keys(DEBUG_VIEWS).indexOf(b) : 99));
  for (const key of keys) {
    const tab = document.createElement('button');
    tab.type = 'button';
    tab.setAttribute('role', 'tab');
    tab.id = `tab-${key}`;
    tab.dataset.key = key;
    tab.setAttribute('aria-controls', 'debug-image');
    tab.textContent = DEBUG_VIEWS[key]?.[0] || key.replace(/_/g, ' ');
    tab.addEventListener('click', () => selectTab(key));
    tab.addEventListener('keydown', (e) => {
      const all = [...tabs.children];
      const d = e.key === 'ArrowRight' ? 1 : e.key === 'ArrowLeft' ? -1 : 0;
      if (!d) return;
      e.preventDefault();
      const next = all[(all.indexOf(tab) + d + all.length) % all.length];
      next.focus();
      selectTab(next.dataset.key);
    });
    tabs.append(tab);
  }
  const keep = state.debugTab && keys.includes(state.debugTab) ? state.debugTab : keys[0];
  if (keep) selectTab(keep);
}

function selectTab(key) {
  state.debugTab = key;
  for (const tab of document.querySelectorAll('#tabs [role="tab"]')) {
    const on = tab.dataset.key === key;
    tab.setAttribute('aria-selected', String(on));
    tab.tabIndex = on ? 0 : -1;
    if (on) $('#debug-image').setAttribute('aria-labelledby', tab.id);
  }
  const img = $('#debug-img');
  const b64 = state.debugImages?.[key];
  if (!b64) {
    img.hidden = true;
    return;
  }
  const caption = DEBUG_VIEWS[key]?.[1] || key;
  img.src = `data:image/png;base64,${b64}`;
  img.alt = caption;
  img.hidden = false;
  img.dataset.key = key;
  $('#debug-caption').textContent = caption;
}

function showStats(info, label) {
  const pts = info.strands * info.pointsPerStrand;
  $('#stats').textContent = `${label} · ${fmtInt(info.strands)} strands · ${fmtInt(pts)} points · ${fmtBytes(info.bytes)}`;
  $('#viewer-empty').hidden = true;
}

// ─────────────────────────────────────────────────────────────── downloads
function enableDownloads(on) {
  for (const b of document.querySelectorAll('.downloads button')) b.disabled = !on;
}

const EXT = { glb: 'glb', data: 'data', hair: 'hair', usd: 'usdc' };

function saveBlob(data, name, type) {
  const url = URL.createObjectURL(new Blob([data], { type }));
  const a = document.createElement('a');
  a.href = url;
  a.download = name;
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 30000);
}

async function download(format) {
  const cur = state.current;
  if (!cur) return;
  const status = $('#download-status');
  const name = `hairnet-${cur.label.replace(/[^\w.-]+/g, '_')}-${cur.strands || cur.request.strands}.${EXT[format]}`;
  if (format === 'glb' && cur.glb) { // exactly the file on screen
    saveBlob(cur.glb, name, 'model/gltf-binary');
    status.textContent = `Saved ${name}`;
    return;
  }
  status.textContent = `Preparing ${name}…`;
  try {
    const res = cur.kind === 'reconstruct'
      ? await api.reconstruct({ ...cur.request, format, bust: format === 'usd', debug: false })
      : await api.interpolate({ ...cur.request, format });
    saveBlob(res.data, name, res.headers('Content-Type') || 'application/octet-stream');
    status.textContent = `Saved ${name} (${fmtBytes(res.data.byteLength)})`;
  } catch (e) {
    status.textContent = '';
    showError(e, { onRetry: () => download(format) });
  }
}

// ─────────────────────────────────────────────────────────────── blend
function addToTray(label, latent, mirrorLatent, image) {
  const thumb = URL.createObjectURL(image);
  const item = { id: state.nextId++, label, latent, mirrorLatent, thumb };
  state.tray.push(item);
  while (state.tray.length > MAX_TRAY) {
    const old = state.tray.shift();
    URL.revokeObjectURL(old.thumb);
    state.selected = state.selected.filter((id) => id !== old.id);
  }
  if (state.selected.length < 4) state.selected.push(item.id); // new hairstyles join the blend
  renderTray();
}

function renderTray() {
  const tray = $('#tray');
  tray.replaceChildren();
  for (const item of state.tray) {
    const slot = state.selected.indexOf(item.id);
    const li = document.createElement('li');
    const btn = document.createElement('button');
    btn.type = 'button';
    btn.className = 'tray-item';
    btn.setAttribute('aria-pressed', String(slot >= 0));
    btn.title = slot >= 0 ? `${item.label}: hairstyle ${SLOT[slot]} of the blend (click to leave it out)` : `${item.label}: click to blend it`;
    const img = document.createElement('img');
    img.src = item.thumb;
    img.alt = '';
    const name = document.createElement('span');
    name.className = 'tray-name';
    name.textContent = item.label;
    btn.append(img, name);
    if (slot >= 0 && slot < 4) {
      const badge = document.createElement('span');
      badge.className = 'slot';
      badge.textContent = SLOT[slot];
      btn.append(badge);
    }
    btn.setAttribute('aria-label', `${item.label}${slot >= 0 && slot < 4 ? `, blend slot ${SLOT[slot]}` : ''}`);
    btn.addEventListener('click', () => toggleSelected(item.id));
    li.append(btn);
    tray.append(li);
  }
  updateBlendControls();
}

function toggleSelected(id) {
  const i = state.selected.indexOf(id);
  if (i >= 0) state.selected.splice(i, 1);
  else if (state.selected.length < 4) state.selected.push(id);
  renderTray();
}

function selectedItems() {
  return state.selected.map((id) => state.tray.find((t) => t.id === id)).filter(Boolean);
}

function updateBlendControls() {
  const items = selectedItems();
  const n = items.length;
  $('#blend2').hidden = n !== 2;
  $('#blend4').hidden = n !== 4;
  const help = $('#blend-help');
  if (state.tray.length === 0) help.textContent = 'Reconstruct two portraits to blend between them, or four for a 2D blend (paper Fig. 12).';
  else if (n < 2) help.textContent = state.tray.length < 2 ? 'Reconstruct one more portrait to blend.' : 'Select two or four hairstyles to blend.';
  else if (n === 3) help.textContent = 'Select one more for a 2D blend of four, or leave one out to blend two.';
  else if (n === 2) help.textContent = `Move the slider: the strands are decoded from a mix of the two latent codes.`;
  else help.textContent = 'Drag in the square: the four corners are the four hairstyles (bilinear blend).';
  if (n === 2) {
    $('#end-a').textContent = `A · ${items[0].label}`;
    $('#end-b').textContent = `B · ${items[1].label}`;
  }
  for (const [cls, k] of [['c00', 0], ['c10', 1], ['c01', 2], ['c11', 3]]) {
    const el = document.querySelector(`#pad .${cls}`);
    if (items[k]) {
      el.style.backgroundImage = `url("${items[k].thumb}")`;
      el.title = `${SLOT[k]} · ${items[k].label}`;
    }
  }
}

function blendRequest() {
  const items = selectedItems();
  const base = { latents: items.map((i) => i.latent), strands: strandsChoice(), refine: $('#refine').checked };
  // both codes of every hairstyle: the frames are then averaged as the answers were
  if (items.every((i) => i.mirrorLatent)) base.mirror_latents = items.map((i) => i.mirrorLatent);
  if (items.length === 2) {
    const t = Number($('#blend-t').value);
    return { ...base, weights: [1 - t, t], _label: `${Math.round(100 * (1 - t))}% ${items[0].label} + ${Math.round(100 * t)}% ${items[1].label}` };
  }
  if (items.length === 4) {
    const s = Number($('#blend-s').value);
    const t = Number($('#blend-u').value);
    return { ...base, corners: [s, t], _label: `blend s ${s.toFixed(2)}, t ${t.toFixed(2)}` };
  }
  return null;
}

async function runBlend() {
  const b = state.blend;
  if (b.inFlight) { b.dirty = true; return; }
  const req = blendRequest();
  if (!req) return;
  const { _label: label, ...body } = req;
  b.inFlight = true;
  b.dirty = false;
  const status = $('#blend-status');
  status.textContent = 'Blending…';
  setBodyState('busy');
  const t0 = performance.now();
  try {
    const res = await api.interpolate({ ...body, format: 'glb' });
    const t1 = performance.now();
    if (!viewer) throw new Error('this browser cannot show 3D (no WebGL 2)');
    const info = await viewer.showGlb(res.data, { frame: !viewer.hair });
    const t2 = performance.now();
    state.current = { kind: 'blend', request: body, glb: res.data, label: 'blend', strands: body.strands };
    showStats(info, label);
    enableDownloads(true);
    const server = parseServerTiming(res.headers('Server-Timing'));
    showTimings(server, { download: t1 - t0 - (server.total || 0), build: t2 - t1 }, 'blend');
    status.textContent = `${label} · ${fmtMs(t2 - t0)}`;
    setBodyState('ready');
  } catch (e) {
    setBodyState('error');
    status.textContent = e instanceof ApiError ? e.plain.title : 'Blend failed';
    showError(e, { onRetry: runBlend });
  } finally {
    b.inFlight = false;
    if (b.dirty) runBlend(); // the slider moved meanwhile: show where it is now
  }
}

function setupBlend() {
  const t = $('#blend-t');
  const out = $('#blend-t-out');
  const onT = () => {
    out.textContent = `${Math.round(100 * Number(t.value))} % B`;
    runBlend();
  };
  t.addEventListener('input', onT);

  const s = $('#blend-s');
  const u = $('#blend-u');
  const pad = $('#pad');
  const puck = $('#puck');
  const place = () => {
    puck.style.left = `${100 * Number(s.value)}%`;
    puck.style.top = `${100 * Number(u.value)}%`;
    $('#blend-st-out').textContent = `s ${Number(s.value).toFixed(2)} · t ${Number(u.value).toFixed(2)}`;
  };
  const onST = () => { place(); runBlend(); };
  s.addEventListener('input', onST);
  u.addEventListener('input', onST);
  const fromPointer = (e) => {
    const r = pad.getBoundingClientRect();
    s.value = String(Math.min(1, Math.max(0, (e.clientX - r.left) / r.width)));
    u.value = String(Math.min(1, Math.max(0, (e.clientY - r.top) / r.height)));
    onST();
  };
  pad.addEventListener('pointerdown', (e) => { pad.setPointerCapture(e.pointerId); fromPointer(e); });
  pad.addEventListener('pointermove', (e) => { if (pad.hasPointerCapture(e.pointerId)) fromPointer(e); });
  place();
}

// ─────────────────────────────────────────────────────────────── view controls
function setupViewControls() {
  for (const r of document.querySelectorAll('input[name="colour"]')) {
    r.addEventListener('change', () => viewer.setMode(r.value));
  }
  $('#show-bust').addEventListener('change', (e) => viewer.setBust(e.target.checked));
  $('#spin').addEventListener('change', (e) => viewer.setSpin(e.target.checked));
  $('#reset-view').addEventListener('click', () => viewer.resetView());
  $('#over-photo').addEventListener('change', updateOverPhoto);
  for (const b of document.querySelectorAll('.downloads button')) {
    b.addEventListener('click', () => download(b.dataset.format));
  }
  if (window.matchMedia('(prefers-reduced-motion: reduce)').matches) $('#spin').checked = false;
}

// ─────────────────────────────────────────────────────────────── start
function main() {
  setBodyState('idle');
  setupInputs();
  setupBlend();
  setupMaskEditor();
  if (!webglAvailable()) {
    $('#viewer-empty').innerHTML = '<p>This browser cannot show 3D (WebGL 2 is off or missing).</p><p class="help">Downloads still work.</p>';
    setBodyState('no-webgl');
  } else {
    viewer = new Viewer($('#canvas'));
    setupViewControls();
  }
  watchService();
  // for tests and debugging in the console
  window.hairnet = { state, api, get viewer() { return viewer; }, get maskEditor() { return maskEditor; } };
}

main();
