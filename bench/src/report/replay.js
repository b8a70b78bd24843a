// The replay page: draws window.REPLAY (replay-data.js) on one canvas at the slider's time.
// World to pixel: px = ox + x * scale, py = oy - y * scale (the canvas's data-* attributes).
(function () {
  const R = window.REPLAY;
  const canvas = document.getElementById('floor');
  if (!R) { document.body.dataset.error = 'replay-data.js did not load'; return; }
  const m = R.map;
  const W = m.cols * m.res, H = m.rows * m.res;
  // Fixed size (no dependence on the window), so a test can compute the transform too.
  const scale = Math.min(1000 / W, 700 / H);
  const cw = Math.round(W * scale), ch = Math.round(H * scale);
  canvas.width = cw; canvas.height = ch;
  const ox = -m.x0 * scale, oy = ch + m.y0 * scale;
  Object.assign(canvas.dataset, { scale: scale, ox: ox, oy: oy });
  const px = (x) => ox + x * scale, py = (y) => oy - y * scale;
  const ctx = canvas.getContext('2d');

  // The floor plan once, off screen.
  const floor = document.createElement('canvas');
  floor.width = cw; floor.height = ch;
  const f = floor.getContext('2d');
  f.fillStyle = '#fff'; f.fillRect(0, 0, cw, ch);
  f.fillStyle = '#5a5a5a';
  for (let i = 0; i < m.runs.length; i += 3) {
    const r = m.runs[i], a = m.runs[i + 1], b = m.runs[i + 2];
    const x0 = px(m.x0 + a * m.res), y1 = py(m.y0 + (r + 1) * m.res);
    // 0.6 px of overlap: rows at fractional pixels would otherwise leave anti-aliased seams.
    f.fillRect(x0, y1, Math.max((b - a) * m.res * scale, 1) + 0.6, Math.max(m.res * scale, 1) + 0.6);
  }
  f.strokeStyle = '#c8c8c8'; f.lineWidth = 2;
  const vx = (i) => R.vertices[2 * i] / 100, vy = (i) => R.vertices[2 * i + 1] / 100;
  const index = new Map(R.ids.map((id, i) => [id, i]));
  f.beginPath();
  for (let i = 0; i < R.edges.length; i += 2) {
    const a = index.get(R.edges[i]), b = index.get(R.edges[i + 1]);
    f.moveTo(px(vx(a)), py(vy(a))); f.lineTo(px(vx(b)), py(vy(b)));
  }
  f.stroke();

  // Poses: delta-coded per robot, 1 cm / 0.01 rad, one frame per 1 / hz s.
  const frames = R.poses.length ? R.poses[0].length / 3 : 0;
  const poses = R.poses.map((d) => {
    const out = new Float64Array(d.length);
    let x = 0, y = 0, t = 0;
    for (let i = 0; i < d.length; i += 3) {
      x += d[i]; y += d[i + 1]; t += d[i + 2];
      out[i] = x / 100; out[i + 1] = y / 100; out[i + 2] = t / 100;
    }
    return out;
  });
  const pose = (k, t) => {
    const u = Math.min(Math.max(t * R.hz, 0), frames - 1);
    const i = Math.floor(u), j = Math.min(i + 1, frames - 1), s = u - i;
    const p = poses[k];
    let dt = p[3 * j + 2] - p[3 * i + 2];
    dt = Math.atan2(Math.sin(dt), Math.cos(dt));
    return [p[3 * i] + (p[3 * j] - p[3 * i]) * s, p[3 * i + 1] + (p[3 * j + 1] - p[3 * i + 1]) * s, p[3 * i + 2] + dt * s];
  };
  const down = (k, t) => R.down.some((d) => d[0] === k && d[1] <= t && t < d[2]);
  const last = (list, t, at) => {  // index of the last entry at or before t (-1: none)
    let lo = 0, hi = list.length;
    while (lo < hi) { const mid = (lo + hi) >> 1; if (at(list[mid]) <= t) lo = mid + 1; else hi = mid; }
    return lo - 1;
  };
  const idleColour = (v) => {  // green at 0 to red at the trial's longest idleness
    const u = Math.min(Math.max(v / R.idleness.max, 0), 1);
    return 'rgb(' + Math.round(40 + 200 * u) + ',' + Math.round(180 - 150 * u) + ',40)';
  };

  function draw(t) {
    ctx.drawImage(floor, 0, 0);
    const w = last(R.walls, t, (e) => e[0]);
    if (w >= 0) {
      const e = R.walls[w];
      for (let i = 1; i + 4 < e.length; i += 5) {
        const cx = e[i] / 100, cy = e[i + 1] / 100, sx = e[i + 2] / 100, sy = e[i + 3] / 100;
        ctx.fillStyle = e[i + 4] ? 'rgba(40,40,40,0.95)' : 'rgba(150,150,150,0.55)';
        ctx.fillRect(px(cx - sx / 2), py(cy + sy / 2), sx * scale, sy * scale);
      }
    }
    const nv = R.ids.length;
    const row = Math.min(Math.floor(t / R.idleness.period), R.idleness.values.length / nv - 1);
    for (let i = 0; i < nv; i++) {
      const v = row >= 0 ? R.idleness.values[row * nv + i] : 0;
      ctx.beginPath(); ctx.arc(px(vx(i)), py(vy(i)), 6, 0, 2 * Math.PI);
      ctx.fillStyle = idleColour(v); ctx.fill();
      ctx.strokeStyle = '#333'; ctx.lineWidth = 1; ctx.stroke();
    }
    const P = R.people;
    if (P.count > 0) {
      const pf = P.frames.length / (3 * P.count);
      const fi = Math.min(Math.max(Math.round(t * R.hz), 0), pf - 1);
      for (let k = 0; k < P.count; k++) {
        const b = 3 * (fi * P.count + k);
        if (!P.frames[b + 2]) continue;
        ctx.beginPath(); ctx.arc(px(P.frames[b] / 100), py(P.frames[b + 1] / 100), Math.max(P.radius * scale, 4), 0, 2 * Math.PI);
        ctx.fillStyle = '#f2bf1a'; ctx.fill(); ctx.strokeStyle = '#7a5a00'; ctx.stroke();
      }
    }
    R.robots.forEach((r, k) => {
      const [x, y, th] = pose(k, t);
      const rad = Math.max(r.radius * scale, 5);
      ctx.beginPath(); ctx.arc(px(x), py(y), rad, 0, 2 * Math.PI);
      if (down(k, t)) { ctx.strokeStyle = r.colour; ctx.lineWidth = 2; ctx.stroke(); return; }
      ctx.fillStyle = r.colour; ctx.fill();
      ctx.beginPath(); ctx.moveTo(px(x), py(y));
      ctx.lineTo(px(x + Math.cos(th) * 2 * rad / scale), py(y + Math.sin(th) * 2 * rad / scale));
      ctx.strokeStyle = r.colour; ctx.lineWidth = 2; ctx.stroke();
    });
    canvas.dataset.t = t.toFixed(2);
    ticker(t);
    clock.textContent = t.toFixed(1) + ' s / ' + R.duration.toFixed(0) + ' s';
  }

  const list = document.getElementById('ticker');
  let shownUpTo = -2;
  function ticker(t) {
    const n = last(R.events, t, (e) => e[0]);
    if (n === shownUpTo) return;
    shownUpTo = n;
    list.textContent = '';
    for (let i = n; i >= 0 && i > n - 30; i--) {
      const e = R.events[i], li = document.createElement('li');
      li.className = e[1];
      const b = document.createElement('b'); b.textContent = e[0].toFixed(1) + ' s';
      li.append(b, e[2]);
      list.append(li);
    }
  }

  const legend = document.getElementById('legend');
  R.robots.forEach((r, k) => {
    const s = document.createElement('span'), i = document.createElement('i');
    i.style.background = r.colour; s.append(i, k + ' ' + r.name); legend.append(s);
  });
  legend.insertAdjacentHTML('beforeend', '<span><i style="background:#f2bf1a"></i>person</span>' +
    '<span><i style="background:rgb(40,180,40)"></i>vertex just visited</span>' +
    '<span><i style="background:rgb(240,30,40)"></i>longest idleness</span>');

  const slider = document.getElementById('slider'), clock = document.getElementById('clock');
  const play = document.getElementById('play'), speed = document.getElementById('speed');
  for (const v of [1, 5, 10, 30, 60, 120]) speed.add(new Option(v + 'x', v, v === 30, v === 30));
  slider.max = R.duration;
  let t = 0, playing = false, wall = 0;
  const hash = /[#&]t=([0-9.]+)/.exec(location.hash);
  if (hash) t = Math.min(parseFloat(hash[1]), R.duration);
  slider.value = t;
  slider.addEventListener('input', () => { t = parseFloat(slider.value); draw(t); });
  play.addEventListener('click', () => {
    playing = !playing; play.textContent = playing ? 'pause' : 'play';
    if (playing) { wall = performance.now(); requestAnimationFrame(step); }
  });
  function step(now) {
    if (!playing) return;
    t = Math.min(t + (now - wall) / 1000 * parseFloat(speed.value), R.duration);
    wall = now; slider.value = t; draw(t);
    if (t >= R.duration) { playing = false; play.textContent = 'play'; return; }
    requestAnimationFrame(step);
  }
  draw(t);
  const b = canvas.getBoundingClientRect();
  Object.assign(canvas.dataset, { left: b.left, top: b.top });
  document.body.dataset.ready = '1';
})();
