// The HairNet HTTP API as the page uses it (issue 5, service/routers/).
//
// Requests go through XMLHttpRequest rather than fetch() because it reports upload and
// download progress, which the page shows as its progress bar. Every answer that is not
// 2xx becomes an ApiError carrying the service's {"error": {"code", "message"}} body,
// the HTTP status and Retry-After, and a sentence for people (`plain`).

export class ApiError extends Error {
  constructor(status, code, message, retryAfter = null) {
    super(message);
    this.status = status;
    this.code = code;
    this.retryAfter = retryAfter;
  }

  get retryable() {
    return this.status === 503 || this.status === 0 || this.status === 504 || this.code === 'inference_failed';
  }

  // The error in plain words: { title, body }.
  get plain() {
    return plainWords(this);
  }
}

const MB = 1024 * 1024;

function plainWords(e) {
  const c = e.code;
  const m = e.message || '';
  if (e.status === 0) {
    return { title: 'The service cannot be reached', body: 'Check that it is running and that you are online, then retry.' };
  }
  if (c === 'no_face') {
    return { title: 'No face found', body: 'We could not find a face in this photo. Use a portrait where the face is visible and roughly frontal.' };
  }
  if (c === 'too_large' || c === 'image_too_large' || c === 'too_many_pixels' || e.status === 413) {
    return { title: 'File too large', body: 'This file is too large for the service. Use a smaller image (a few megapixels is plenty).' };
  }
  if (c === 'not_an_image' || c === 'unsupported_format' || c === 'unsupported_media_type') {
    return { title: 'Not an image we can read', body: 'Use a JPEG, PNG or WebP file.' };
  }
  if (c === 'corrupt_image' || c === 'truncated_image' || c === 'empty_image' || c === 'invalid_image') {
    return { title: 'The image cannot be read', body: 'The file looks damaged or empty. Try another copy of the photo.' };
  }
  if (c === 'image_too_small') {
    return { title: 'Image too small', body: 'Use a larger photo: the face should be at least a couple of hundred pixels tall.' };
  }
  if (c === 'mask_size_mismatch') {
    return { title: 'The mask does not fit the photo', body: 'The hair mask must have the same width and height as the portrait.' };
  }
  if (c === 'empty_mask') {
    return { title: 'The mask is empty', body: 'The hair mask has no hair in it. Paint the hair white, or remove the mask.' };
  }
  if (c === 'invalid_mask') {
    return { title: 'The mask cannot be used', body: 'Use a black-and-white PNG the same size as the photo, or remove the mask.' };
  }
  if (c === 'invalid_orientation_image') {
    return { title: 'Not an orientation image', body: m || 'Orientation images are 256×256 PNGs as the HairNet tools write them.' };
  }
  if (c === 'overloaded' || c === 'shutting_down' || c === 'model_unavailable' || e.status === 503) {
    const wait = e.retryAfter ? ` in ${e.retryAfter} s` : '';
    return { title: 'The service is busy', body: `Too many requests right now. Retry${wait}.` };
  }
  if (c === 'deadline_exceeded' || e.status === 504) {
    return { title: 'That took too long', body: 'The service ran out of time. Retry, or choose fewer strands.' };
  }
  if (c === 'unauthorized' || e.status === 401) {
    return { title: 'API key needed', body: 'This service needs an API key: enter it under Options.' };
  }
  if (c === 'not_implemented') {
    return { title: 'Not available on this server', body: m };
  }
  if (e.status >= 500) {
    return { title: 'The service failed', body: 'Something went wrong on the server. Retry; if it keeps failing, tell the operator.' };
  }
  return { title: 'The request was refused', body: m || `HTTP ${e.status}` };
}

// Server-Timing: "preprocess;dur=12.3, encoder;dur=4.5" → { preprocess: 12.3, encoder: 4.5 }.
// The service writes stage names with '-' where its JSON timings have '.'.
export function parseServerTiming(header) {
  const out = {};
  if (!header) return out;
  for (const part of header.split(',')) {
    const [name, ...params] = part.trim().split(';');
    const dur = params.map((p) => p.trim()).find((p) => p.startsWith('dur='));
    if (name && dur) out[name.replace(/^preprocess-/, 'preprocess.')] = Number(dur.slice(4));
  }
  return out;
}

// X-Latent: base64 of little-endian float32 → plain array of numbers.
export function parseLatentHeader(header) {
  if (!header) return null;
  const bin = atob(header);
  const bytes = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
  const view = new DataView(bytes.buffer);
  const z = new Array(bytes.length / 4);
  for (let i = 0; i < z.length; i++) z[i] = view.getFloat32(4 * i, true);
  return z;
}

export class Api {
  constructor(base = '') {
    this.base = base;
    this.apiKey = '';
  }

  // One request. body: FormData or a plain object (sent as JSON). responseType: 'json' |
  // 'arraybuffer'. onProgress({ phase: 'upload'|'server'|'download', loaded, total }).
  // Resolves { data, headers: (name) => value, status }. `signal` aborts.
  request(method, path, { body = null, responseType = 'json', onProgress = null, signal = null } = {}) {
    return new Promise((resolve, reject) => {
      const xhr = new XMLHttpRequest();
      xhr.open(method, this.base + path);
      xhr.responseType = 'arraybuffer'; // errors are JSON even when we asked for a file
      if (this.apiKey) xhr.setRequestHeader('X-API-Key', this.apiKey);
      let payload = body;
      if (body && !(body instanceof FormData)) {
        xhr.setRequestHeader('Content-Type', 'application/json');
        payload = JSON.stringify(body);
      }
      if (onProgress) {
        xhr.upload.onprogress = (ev) => onProgress({ phase: 'upload', loaded: ev.loaded, total: ev.lengthComputable ? ev.total : 0 });
        xhr.upload.onload = () => onProgress({ phase: 'server' });
        xhr.onprogress = (ev) => { // an error body is no download of the result
          if (xhr.status >= 200 && xhr.status < 300) onProgress({ phase: 'download', loaded: ev.loaded, total: ev.lengthComputable ? ev.total : 0 });
        };
      }
      const abort = () => xhr.abort();
      if (signal) {
        if (signal.aborted) { reject(new DOMException('aborted', 'AbortError')); return; }
        signal.addEventListener('abort', abort, { once: true });
      }
      xhr.onabort = () => reject(new DOMException('aborted', 'AbortError'));
      xhr.onerror = () => reject(new ApiError(0, 'network', 'the service cannot be reached'));
      xhr.onload = () => {
        signal?.removeEventListener('abort', abort);
        const headers = (name) => xhr.getResponseHeader(name);
        const buf = xhr.response;
        if (xhr.status < 200 || xhr.status >= 300) {
          let code = 'error';
          let message = `HTTP ${xhr.status}`;
          try {
            const err = JSON.parse(new TextDecoder().decode(buf)).error;
            if (err) ({ code, message } = err);
          } catch { /* not JSON: a proxy's page */ }
          const ra = Number(headers('Retry-After'));
          reject(new ApiError(xhr.status, code, message, Number.isFinite(ra) && ra > 0 ? ra : null));
          return;
        }
        let data = buf;
        if (responseType === 'json') {
          try {
            data = JSON.parse(new TextDecoder().decode(buf));
          } catch {
            reject(new ApiError(xhr.status, 'bad_answer', 'the service sent an answer that is not JSON'));
            return;
          }
        }
        resolve({ data, headers, status: xhr.status });
      };
      xhr.send(payload);
    });
  }

  async ready() {
    const r = await fetch(this.base + '/readyz', { cache: 'no-store' });
    return r.json();
  }

  async model() {
    const { data } = await this.request('GET', '/v1/model');
    return data;
  }

  // POST /reconstruct. fields: { image: File, mask?: File, strands, format, refine, debug,
  // input, bust, fit }.
  reconstruct(fields, opts = {}) {
    const form = new FormData();
    form.append('image', fields.image, fields.image.name || 'portrait');
    if (fields.mask) form.append('mask', fields.mask, fields.mask.name || 'mask');
    for (const k of ['strands', 'format', 'refine', 'debug', 'input', 'bust', 'fit']) {
      if (fields[k] !== undefined && fields[k] !== null) form.append(k, String(fields[k]));
    }
    const responseType = fields.format === 'json' || !fields.format ? 'json' : 'arraybuffer';
    return this.request('POST', '/reconstruct', { body: form, responseType, ...opts });
  }

  // POST /interpolate (JSON body): { latents, mirror_latents?, weights | corners | steps, strands, format, refine }.
  interpolate(body, opts = {}) {
    const responseType = body.format === 'json' || !body.format ? 'json' : 'arraybuffer';
    return this.request('POST', '/interpolate', { body, responseType, ...opts });
  }
}

export const LIMIT_HINT_BYTES = 20 * MB; // the service's default HAIRNET_MAX_BODY_BYTES
