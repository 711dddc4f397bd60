// The status in the headset: a small panel on the left controller, like a watch, with the
// page's mode, phase and link, its log's last line (how the last grasp ended, a refusal), and
// what a ray points at (as the page's tip says it: a red hand's reason). The page's side panel
// is out of sight in an immersive session; this copies what matters of it.
import * as THREE from 'three';

const SIZE_M = [0.16, 0.075]; // the panel, metres
const PX = [512, 240]; // its canvas, pixels
const INK = { placed: '#4ade80', failed: '#f87171', aborted: '#f87171', refused: '#f87171' };

/** The panel: `mesh` (to hang on a controller), `update(pointing)` each frame with what a ray
 * points at ('' for nothing; it redraws only when the text changed), `text()` what it shows. */
export function statusPanel() {
  const canvas = document.createElement('canvas');
  [canvas.width, canvas.height] = PX;
  const ctx = canvas.getContext('2d');
  const texture = new THREE.CanvasTexture(canvas);
  texture.colorSpace = THREE.SRGBColorSpace;
  const mesh = new THREE.Mesh(
    new THREE.PlaneGeometry(...SIZE_M),
    new THREE.MeshBasicMaterial({ map: texture, transparent: true, depthTest: false }),
  );
  mesh.renderOrder = 1; // over whatever it is held in front of
  mesh.position.set(0, 0.05, 0.02); // above the controller, tilted towards the eyes
  mesh.rotation.x = -0.7;
  let shown = null;

  function update(pointing) {
    const status = (id) => document.getElementById(id).textContent;
    const last = document.querySelector('#log li:last-child'); // its time, then its text
    const lines = [
      `${status('st-mode')}, ${status('st-phase')}; link ${status('st-link')}`,
      last ? [...last.childNodes].map((n) => n.textContent).join(' ') : '',
      pointing,
    ];
    const text = lines.join('\n');
    if (text === shown) return;
    shown = text;
    ctx.clearRect(0, 0, ...PX);
    ctx.fillStyle = 'rgba(22, 24, 29, 0.85)';
    ctx.fillRect(0, 0, ...PX);
    ctx.font = '30px system-ui, sans-serif';
    ctx.fillStyle = '#e5e7eb';
    ctx.fillText(lines[0], 16, 48, PX[0] - 32);
    ctx.fillStyle = (last && INK[last.className]) || '#d1d5db';
    wrap(lines[1], 2).forEach((l, i) => ctx.fillText(l, 16, 100 + i * 40, PX[0] - 32));
    ctx.fillStyle = '#facc15';
    ctx.fillText(wrap(pointing, 1)[0], 16, 210, PX[0] - 32);
    texture.needsUpdate = true;
  }

  /** The text cut into at most n lines that fit the canvas (the last one ellipsed). */
  function wrap(text, n) {
    const out = [''];
    for (const word of text.split(/\s+/)) {
      const line = out[out.length - 1];
      const next = line ? `${line} ${word}` : word;
      if (ctx.measureText(next).width <= PX[0] - 32 || !line) out[out.length - 1] = next;
      else if (out.length < n) out.push(word);
      else { out[n - 1] = `${line}…`; break; }
    }
    return out;
  }

  return { mesh, update, text: () => shown };
}
