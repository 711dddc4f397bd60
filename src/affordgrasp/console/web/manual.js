// The manual mode's camera panel (paper step II): the look's camera image in 2D, on which the
// operator drags a line over an object; the line is sent as a `line` message in the image's
// pixels, and the robot grasps across it (affordances.manual_affordance).

const MIN_LINE_PX = 12; // image pixels: a shorter drag is a slip, not a line
const LINE_COLOUR = '#facc15';

/**
 * The panel in `root` (an element holding an <img> and a <canvas> over it).
 * @param {object} o
 * @param {HTMLElement} o.root
 * @param {string} o.token  percent-encoded, for the image's URL
 * @param {(m: object) => void} o.send
 * @param {(cls: string, text: string) => void} o.log
 */
export function cameraPanel({ root, token, send, log }) {
  const img = root.querySelector('img');
  const canvas = root.querySelector('canvas');
  const hint = root.querySelector('.hint');
  const ctx = canvas.getContext('2d');
  let image = null; // the offer's ImageInfo
  let look = null;
  let awaiting = false;
  let line = null; // [[u, v], [u, v]] in image pixels, drawn or being drawn
  let dragging = false;

  /** Image pixels (u, v) of a client point, from where the image is shown. */
  function toImage(x, y) {
    const r = img.getBoundingClientRect();
    return [((x - r.left) / r.width) * image.width, ((y - r.top) / r.height) * image.height];
  }

  /** The client point of image pixel (u, v). */
  function toClient(u, v) {
    const r = img.getBoundingClientRect();
    return { x: r.left + (u / image.width) * r.width, y: r.top + (v / image.height) * r.height };
  }

  function draw() {
    const r = img.getBoundingClientRect();
    canvas.width = Math.max(1, Math.round(r.width));
    canvas.height = Math.max(1, Math.round(r.height));
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    if (!line || !image) return;
    const s = canvas.width / image.width;
    ctx.strokeStyle = LINE_COLOUR;
    ctx.lineWidth = 3;
    ctx.lineCap = 'round';
    ctx.beginPath();
    ctx.moveTo(line[0][0] * s, line[0][1] * s);
    ctx.lineTo(line[1][0] * s, line[1][1] * s);
    ctx.stroke();
  }

  function setHint() {
    hint.textContent = !image || !image.url
      ? 'no camera image in this look'
      : awaiting
        ? `look ${look}: drag a line along an object to grasp it`
        : `look ${look}`;
  }

  canvas.addEventListener('pointerdown', (e) => {
    if (!image || !image.url) return;
    canvas.setPointerCapture(e.pointerId);
    dragging = true;
    const p = toImage(e.clientX, e.clientY);
    line = [p, p];
    draw();
  });
  canvas.addEventListener('pointermove', (e) => {
    if (!dragging) return;
    line[1] = toImage(e.clientX, e.clientY);
    draw();
  });
  canvas.addEventListener('pointerup', (e) => {
    if (!dragging) return;
    dragging = false;
    line[1] = toImage(e.clientX, e.clientY);
    const [[u0, v0], [u1, v1]] = line;
    if (Math.hypot(u1 - u0, v1 - v0) < MIN_LINE_PX) {
      line = null;
      draw();
      log('refused', `a line is at least ${MIN_LINE_PX} pixels of the image: drag further`);
      return;
    }
    const round = (p) => p.map((x) => Math.round(x * 10) / 10);
    send({ type: 'line', uv: line.map(round), look });
    draw();
  });
  new ResizeObserver(draw).observe(img);
  img.addEventListener('load', draw);

  return {
    /** A new offer: its image, when it is another look's. */
    showOffer(offer) {
      awaiting = offer.awaiting;
      if (offer.look !== look) {
        look = offer.look;
        image = offer.image;
        line = null;
        if (image.url) img.src = `${image.url}?token=${token}`;
        else img.removeAttribute('src');
      }
      setHint();
      draw();
    },
    /** The panel is shown in the manual mode. */
    setMode(mode) {
      root.hidden = mode !== 'manual';
      if (!root.hidden) draw();
    },
    // For the page's tests: where image pixels are on the screen, and what is drawn.
    debug: {
      toClient,
      line: () => line,
      image: () => image,
      loaded: () => img.complete && img.naturalWidth > 0 && img.src.includes(`/image/${look}.png`),
    },
  };
}
