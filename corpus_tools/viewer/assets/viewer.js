// The corpus viewer: one pattern's utterances, listed in the page as JSON
// (#corpus-data). An embedded page holds each utterance's media there (MP4 as a data
// URI, the face .glb and the head-frame markers as base64); a linked page holds URLs
// relative to itself: the MP4, and a script that calls corpusViewerMedia(id, media)
// with the glb and markers, loaded when the utterance is picked (only the current
// utterance's media are kept). One time cursor, the video's currentTime, drives everything: the face
// mixer is set to it and the marker plots draw the mocap frame at it.
// #status holds a JSON summary (load errors, durations) for automated checks.
(function () {
  "use strict";
  const T = window.CorpusThree;
  const status = { errors: [], checked: [], ready: false };
  const statusEl = document.getElementById("status");
  const publish = () => { statusEl.textContent = JSON.stringify(status); };
  window.addEventListener("error", (e) => { status.errors.push(String(e.message)); publish(); });
  window.addEventListener("unhandledrejection", (e) => { status.errors.push(String(e.reason)); publish(); });

  const data = JSON.parse(document.getElementById("corpus-data").textContent);
  const select = document.getElementById("utterance");
  const video = document.getElementById("video");
  const cursor = document.getElementById("cursor");
  const timeLabel = document.getElementById("time");
  const textEl = document.getElementById("text");
  const faceCanvas = document.getElementById("face");
  const frontCanvas = document.getElementById("front");
  const plotCanvas = document.getElementById("plot");

  // --- a linked page's media: one <script> per utterance (works from file://)
  const waiting = {};
  let held = null;  // the utterance whose loaded media are held
  window.corpusViewerMedia = (id, media) => { const done = waiting[id]; if (done) done(media); };
  function media(u) {
    if (!u.media) return Promise.resolve();  // embedded
    if (held === u) return Promise.resolve();
    return new Promise((resolve, reject) => {
      const tag = document.createElement("script");
      const finish = () => { delete waiting[u.id]; tag.remove(); };
      waiting[u.id] = (m) => {
        finish();
        if (held) { delete held.glb; delete held.markers; }
        Object.assign(u, m);
        held = u;
        resolve();
      };
      tag.onerror = () => {
        finish();
        reject(new Error(u.id + ": could not load " + u.media + " (a linked page needs its _files directory beside it)"));
      };
      tag.src = u.media;
      document.head.appendChild(tag);
    });
  }

  function bytes(b64) {
    const s = atob(b64);
    const out = new Uint8Array(s.length);
    for (let i = 0; i < s.length; i++) out[i] = s.charCodeAt(i);
    return out;
  }

  // --- face: three.js scene with the glb's morph animation
  const renderer = new T.WebGLRenderer({ canvas: faceCanvas, antialias: true });
  renderer.setPixelRatio(1);
  const scene = new T.Scene();
  scene.background = new T.Color(0x20262c);
  scene.add(new T.AmbientLight(0xffffff, 0.9));
  const key = new T.DirectionalLight(0xffffff, 2.2);
  key.position.set(0.3, 0.4, 1.0);
  scene.add(key);
  const camera = new T.PerspectiveCamera(30, 1, 0.01, 10);
  let face = null, mixer = null, clipDuration = 0;

  function resize() {
    const w = faceCanvas.clientWidth || 480, h = Math.round(w * 0.75);
    renderer.setSize(w, h, false);
    camera.aspect = w / h;
    camera.updateProjectionMatrix();
    for (const c of [frontCanvas, plotCanvas]) { c.width = c.clientWidth || 480; c.height = Math.round(c.width * 0.6); }
  }

  function loadGlb(u) {
    return new Promise((resolve, reject) => {
      const buf = bytes(u.glb).buffer;
      new T.GLTFLoader().parse(buf, "", (gltf) => {
        if (face) scene.remove(face);
        face = gltf.scene;
        scene.add(face);
        const box = new T.Box3().setFromObject(face);
        const centre = box.getCenter(new T.Vector3());
        const size = box.getSize(new T.Vector3()).length();
        camera.position.set(centre.x, centre.y, centre.z + 2.0 * size);
        camera.lookAt(centre);
        const clip = gltf.animations[0];
        mixer = new T.AnimationMixer(face);
        const action = mixer.clipAction(clip);
        action.setLoop(T.LoopOnce, 1);
        action.clampWhenFinished = true;
        action.play();
        clipDuration = clip.duration;
        resolve(clip.duration);
      }, (err) => reject(new Error(u.id + ": glb: " + (err && err.message ? err.message : err))));
    });
  }

  function loadVideo(u) {
    return new Promise((resolve, reject) => {
      const done = () => { cleanup(); resolve(video.duration); };
      const fail = () => { cleanup(); reject(new Error(u.id + ": video: " + (video.error ? video.error.message || video.error.code : "error"))); };
      const cleanup = () => { video.removeEventListener("loadedmetadata", done); video.removeEventListener("error", fail); };
      video.addEventListener("loadedmetadata", done);
      video.addEventListener("error", fail);
      video.src = u.video;
      video.load();
    });
  }

  // --- markers: head-frame trajectories (front view x-y, and y against time)
  let cur = null;  // {u, xyz: Float32Array, nf, nm, plotIdx: [...]}
  const COLOURS = ["#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"];

  function prepareMarkers(u) {
    const m = u.markers;
    const xyz = new Float32Array(bytes(m.xyz).buffer);
    const nf = m.n_frames, nm = m.names.length;
    let xmin = Infinity, xmax = -Infinity, ymin = Infinity, ymax = -Infinity;
    const spread = [];
    for (let j = 0; j < nm; j++) {
      let s = 0, s2 = 0, n = 0;
      for (let f = 0; f < nf; f++) {
        const o = (f * nm + j) * 3, x = xyz[o], y = xyz[o + 1];
        if (Number.isNaN(x)) continue;
        if (m.regions[j] !== "neck") { xmin = Math.min(xmin, x); xmax = Math.max(xmax, x); ymin = Math.min(ymin, y); ymax = Math.max(ymax, y); }
        s += y; s2 += y * y; n++;
      }
      spread.push(n > 1 && m.regions[j] !== "neck" ? s2 / n - (s / n) * (s / n) : -1);
    }
    const order = spread.map((v, j) => [v, j]).sort((a, b) => b[0] - a[0]).slice(0, 4).map((p) => p[1]);
    return { u, xyz, nf, nm, plotIdx: order, box: [xmin, xmax, ymin, ymax] };
  }

  function drawMarkers(t) {
    if (!cur) return;
    const { u, xyz, nf, nm, box } = cur;
    const period = u.mocap_period_s;
    const f = Math.max(0, Math.min(nf - 1, Math.floor(t / period + 1e-6)));
    // front view: every marker's path faintly, the current frame as dots
    let g = frontCanvas.getContext("2d");
    const W = frontCanvas.width, H = frontCanvas.height, pad = 14;
    g.clearRect(0, 0, W, H);
    const sx = (W - 2 * pad) / (box[1] - box[0] || 1), sy = (H - 2 * pad) / (box[3] - box[2] || 1);
    const s = Math.min(sx, sy);
    const px = (x) => W / 2 + (x - (box[0] + box[1]) / 2) * s;
    const py = (y) => H / 2 - (y - (box[2] + box[3]) / 2) * s;
    for (let j = 0; j < nm; j++) {
      if (u.markers.regions[j] === "neck") continue;
      const hl = cur.plotIdx.indexOf(j);
      g.strokeStyle = hl >= 0 ? COLOURS[hl] : "rgba(0,0,0,0.25)";
      g.lineWidth = hl >= 0 ? 1.5 : 1;
      g.beginPath();
      let pen = false;
      for (let k = 0; k < nf; k++) {
        const o = (k * nm + j) * 3;
        if (Number.isNaN(xyz[o])) { pen = false; continue; }
        if (pen) g.lineTo(px(xyz[o]), py(xyz[o + 1])); else g.moveTo(px(xyz[o]), py(xyz[o + 1]));
        pen = true;
      }
      g.stroke();
      const o = (f * nm + j) * 3;
      if (!Number.isNaN(xyz[o])) {
        g.fillStyle = hl >= 0 ? COLOURS[hl] : "#333";
        g.beginPath(); g.arc(px(xyz[o]), py(xyz[o + 1]), 2.5, 0, 2 * Math.PI); g.fill();
      }
    }
    g.fillStyle = "#555"; g.fillText("front view, head frame (x: speaker's left →, y: up), mm", 6, 12);
    // y against time for the markers that move most, with the cursor
    g = plotCanvas.getContext("2d");
    const PW = plotCanvas.width, PH = plotCanvas.height;
    g.clearRect(0, 0, PW, PH);
    const dur = nf * period;
    const rowH = (PH - 20) / cur.plotIdx.length;
    cur.plotIdx.forEach((j, r) => {
      let lo = Infinity, hi = -Infinity;
      for (let k = 0; k < nf; k++) { const y = xyz[(k * nm + j) * 3 + 1]; if (!Number.isNaN(y)) { lo = Math.min(lo, y); hi = Math.max(hi, y); } }
      const top = 14 + r * rowH, span = hi - lo || 1;
      g.strokeStyle = COLOURS[r]; g.lineWidth = 1.5; g.beginPath();
      let pen = false;
      for (let k = 0; k < nf; k++) {
        const y = xyz[(k * nm + j) * 3 + 1];
        if (Number.isNaN(y)) { pen = false; continue; }
        const X = 40 + (k * period / dur) * (PW - 50), Y = top + rowH - 4 - ((y - lo) / span) * (rowH - 8);
        if (pen) g.lineTo(X, Y); else g.moveTo(X, Y);
        pen = true;
      }
      g.stroke();
      g.fillStyle = COLOURS[r];
      g.fillText(u.markers.names[j] + " y (" + span.toFixed(1) + " mm)", 42, top + 10);
    });
    const cx = 40 + (t / dur) * (PW - 50);
    g.strokeStyle = "#000"; g.lineWidth = 1; g.beginPath(); g.moveTo(cx, 12); g.lineTo(cx, PH - 4); g.stroke();
    g.fillStyle = "#555"; g.fillText("vertical position against time, mocap frame " + f, 6, 10);
  }

  function showTime(t) {
    if (mixer) { mixer.setTime(Math.min(t, Math.max(clipDuration - 1e-4, 0))); }
    renderer.render(scene, camera);
    drawMarkers(t);
    timeLabel.textContent = t.toFixed(3) + " s";
  }

  function tick() {
    const t = video.currentTime || 0;
    if (!video.paused) cursor.value = t;
    showTime(t);
    if (!video.paused) requestAnimationFrame(tick);
  }
  video.addEventListener("play", () => requestAnimationFrame(tick));
  video.addEventListener("seeked", tick);
  cursor.addEventListener("input", () => { video.currentTime = parseFloat(cursor.value); showTime(parseFloat(cursor.value)); });

  async function load(i) {
    const u = data.utterances[i];
    textEl.textContent = u.text ? "“" + u.text + "”" : u.category;
    await media(u);
    cur = prepareMarkers(u);
    const [vd, cd] = await Promise.all([loadVideo(u), loadGlb(u)]);
    cursor.max = cd; cursor.step = u.mocap_period_s; cursor.value = 0;
    resize();
    showTime(0);
    return { id: u.id, video_duration_s: vd, clip_duration_s: cd, n_video_frames: u.n_video_frames };
  }

  data.utterances.forEach((u, i) => {
    const o = document.createElement("option");
    o.value = String(i);
    o.textContent = u.id + (u.text ? " — " + u.text : " (" + u.category + ")");
    select.appendChild(o);
  });
  select.addEventListener("change", () => load(parseInt(select.value, 10)).catch((e) => { status.errors.push(String(e.message || e)); publish(); }));
  window.addEventListener("resize", () => { resize(); showTime(video.currentTime || 0); });

  (async () => {
    resize();
    try {
      // "#check-all": load every utterance once (for the page's automated test)
      const all = location.hash === "#check-all";
      const order = all ? data.utterances.map((_, i) => i).reverse() : [0];
      for (const i of order) { status.checked.push(await load(i)); publish(); }
      select.value = "0";
      // show a moment with motion: a third of the way in
      const t = Math.min(cursor.max / 3, cursor.max);
      cursor.value = t;
      video.currentTime = t;
      showTime(t);
    } catch (e) {
      status.errors.push(String(e.message || e));
    }
    status.ready = true;
    publish();
  })();
})();
