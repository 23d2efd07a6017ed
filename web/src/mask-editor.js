// The hair-mask editor: paint on the photo to add hair or erase it, starting from the
// service's automatic mask or from nothing, and export the result as the PNG the API's
// `mask` field takes (white = hair, black = not, the photo's own width and height).
//
// The mask lives in an off-screen canvas at the photo's resolution; its alpha channel is
// the mask (painted opaque in the tint colour, erased with destination-out), so the view
// is the photo with that canvas drawn over it half-transparent. Brush strokes are
// anti-aliased; the export keeps a pixel as hair when its alpha is at least half.
// Undo keeps the mask as it was before each stroke, clear or load: up to UNDO_LIMIT steps
// and UNDO_BYTES of snapshots (a 12-megapixel photo's mask is 48 MB of RGBA: 5 steps).

const UNDO_LIMIT = 12;
const UNDO_BYTES = 256 * 2 ** 20;
const TINT = [40, 220, 90]; // the painted hair on screen

export class MaskEditor {
  // canvas: the visible <canvas>; onChange(editor): called after every edit
  constructor(canvas, { onChange = () => {} } = {}) {
    this.canvas = canvas;
    this.ctx = canvas.getContext('2d');
    this.mask = document.createElement('canvas');
    this.mctx = this.mask.getContext('2d', { willReadFrequently: true });
    this.photo = null; // ImageBitmap
    this.mode = 'add'; // 'add' | 'erase'
    this.brush = 24; // diameter, screen px
    this.undoStack = [];
    this.onChange = onChange;
    this.stroke = null; // { id, last: [x, y] } while the pointer paints
    this.edits = 0; // strokes, clears and loads since the photo was set
    canvas.addEventListener('pointerdown', (e) => this.down(e));
    canvas.addEventListener('pointermove', (e) => this.move(e));
    canvas.addEventListener('pointerup', (e) => this.up(e));
    canvas.addEventListener('pointercancel', (e) => this.up(e));
  }

  get width() { return this.mask.width; }
  get height() { return this.mask.height; }

  // A new photo (File or Blob): an empty mask of its size, no undo history.
  async setPhoto(file) {
    this.photo = await createImageBitmap(file, { imageOrientation: 'from-image' });
    const { width, height } = this.photo;
    for (const c of [this.canvas, this.mask]) { c.width = width; c.height = height; }
    this.undoStack = [];
    this.edits = 0;
    this.render();
    this.onChange(this);
  }

  // Photo px per screen px of the visible canvas (it is scaled by CSS to fit).
  scale() {
    const r = this.canvas.getBoundingClientRect();
    return r.width > 0 ? this.canvas.width / r.width : 1;
  }

  brushPx() { return Math.max(1, this.brush * this.scale()); }

  toPhoto(e) {
    const r = this.canvas.getBoundingClientRect();
    const s = this.scale();
    return [(e.clientX - r.left) * s, (e.clientY - r.top) * s];
  }

  pushUndo() {
    if (!this.photo) return;
    this.undoStack.push(this.mctx.getImageData(0, 0, this.width, this.height));
    const steps = Math.max(2, Math.min(UNDO_LIMIT, Math.floor(UNDO_BYTES / (4 * this.width * this.height))));
    while (this.undoStack.length > steps) this.undoStack.shift();
  }

  undo() {
    const prev = this.undoStack.pop();
    if (!prev) return false;
    this.mctx.putImageData(prev, 0, 0);
    this.edits += 1;
    this.render();
    this.onChange(this);
    return true;
  }

  clear() {
    if (!this.photo) return;
    this.pushUndo();
    this.mctx.clearRect(0, 0, this.width, this.height);
    this.edits += 1;
    this.render();
    this.onChange(this);
  }

  // Replace the mask by a black-and-white PNG (Blob), scaled to the photo if its size differs
  // (the service draws its debug mask at its working resolution for very large photos).
  async load(blob) {
    if (!this.photo) return;
    const img = await createImageBitmap(blob);
    const tmp = document.createElement('canvas');
    tmp.width = this.width;
    tmp.height = this.height;
    const t = tmp.getContext('2d', { willReadFrequently: true });
    t.drawImage(img, 0, 0, this.width, this.height);
    const src = t.getImageData(0, 0, this.width, this.height).data;
    const out = this.mctx.createImageData(this.width, this.height);
    const d = out.data;
    for (let i = 0; i < d.length; i += 4) {
      d[i] = TINT[0]; d[i + 1] = TINT[1]; d[i + 2] = TINT[2];
      d[i + 3] = src[i] >= 128 ? 255 : 0;
    }
    this.pushUndo();
    this.mctx.putImageData(out, 0, 0);
    this.edits += 1;
    this.render();
    this.onChange(this);
  }

  // ─────────────────────────────────────────── painting
  paintSegment(a, b) {
    const m = this.mctx;
    m.save();
    m.globalCompositeOperation = this.mode === 'erase' ? 'destination-out' : 'source-over';
    m.strokeStyle = m.fillStyle = `rgb(${TINT.join(',')})`;
    m.lineWidth = this.brushPx();
    m.lineCap = m.lineJoin = 'round';
    m.beginPath();
    m.moveTo(a[0], a[1]);
    m.lineTo(b[0] + (a[0] === b[0] && a[1] === b[1] ? 0.01 : 0), b[1]);
    m.stroke();
    m.restore();
  }

  down(e) {
    if (!this.photo || e.button > 0) return;
    e.preventDefault();
    this.canvas.setPointerCapture(e.pointerId);
    this.pushUndo();
    const p = this.toPhoto(e);
    this.stroke = { id: e.pointerId, last: p };
    this.paintSegment(p, p);
    this.render();
  }

  move(e) {
    this.showCursor(e);
    if (!this.stroke || e.pointerId !== this.stroke.id) return;
    const events = e.getCoalescedEvents ? e.getCoalescedEvents() : [e];
    for (const ev of events.length ? events : [e]) {
      const p = this.toPhoto(ev);
      this.paintSegment(this.stroke.last, p);
      this.stroke.last = p;
    }
    this.render();
  }

  up(e) {
    if (!this.stroke || e.pointerId !== this.stroke.id) return;
    this.stroke = null;
    this.edits += 1;
    this.onChange(this);
  }

  showCursor(e) {
    this.cursor = this.toPhoto(e);
    if (!this.stroke) this.render();
  }

  render() {
    const c = this.ctx;
    c.clearRect(0, 0, this.canvas.width, this.canvas.height);
    if (!this.photo) return;
    c.drawImage(this.photo, 0, 0);
    c.globalAlpha = 0.55;
    c.drawImage(this.mask, 0, 0);
    c.globalAlpha = 1;
    if (this.cursor) { // the brush outline where the pointer is
      c.beginPath();
      c.arc(this.cursor[0], this.cursor[1], this.brushPx() / 2, 0, 2 * Math.PI);
      c.lineWidth = Math.max(1, this.scale());
      c.strokeStyle = this.mode === 'erase' ? '#ff5a4e' : '#ffffff';
      c.stroke();
    }
  }

  // ─────────────────────────────────────────── export
  // (height × width) Uint8Array, 1 = hair
  bits() {
    const a = this.mctx.getImageData(0, 0, this.width, this.height).data;
    const out = new Uint8Array(this.width * this.height);
    for (let i = 0; i < out.length; i++) out[i] = a[4 * i + 3] >= 128 ? 1 : 0;
    return out;
  }

  hairPixels() { return this.bits().reduce((s, v) => s + v, 0); }

  // The mask as the API takes it: a PNG File, white = hair, the photo's size.
  async toFile(name = 'mask.png') {
    const bits = this.bits();
    const out = document.createElement('canvas');
    out.width = this.width;
    out.height = this.height;
    const o = out.getContext('2d');
    const img = o.createImageData(this.width, this.height);
    for (let i = 0; i < bits.length; i++) {
      const v = bits[i] ? 255 : 0;
      img.data[4 * i] = img.data[4 * i + 1] = img.data[4 * i + 2] = v;
      img.data[4 * i + 3] = 255;
    }
    o.putImageData(img, 0, 0);
    const blob = await new Promise((res) => out.toBlob(res, 'image/png'));
    return new File([blob], name, { type: 'image/png' });
  }
}
