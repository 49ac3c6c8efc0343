// afcontrol report page: one time cursor for the Meshcat scene and the uPlot plots.
// Data: #af-scene (gzip+base64 Meshcat commands), #af-data (gzip+base64 JSON, see afcontrol/report/data.py) and
// #af-poses (gzip+base64 float32 poses; each run's JSON says where its arm's and ghost's are).
// State for tests and users: window.afReport = {ready, time, frame, run, plots: [uPlot], data, errors, timings,
// layout ("one" arm, or "side" by side), side (the side-by-side copies), setLayout(which)}.
// timings (ms since navigation start): start (the page and Meshcat's viewer parsed, this script runs),
// data (the JSON and the poses unpacked), interactive (controls and plots work), scene (meshes handed to Meshcat),
// ready (the arm drawn at the cursor's time); setup = ready - start.
(function () {
  "use strict";
  const R = window.afReport = {ready: false, time: 0, frame: 0, run: 0, plots: [], data: null, errors: [],
                               layout: "one", side: null};
  const COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf",
                  "#bcbd22", "#7f7f7f"];
  const SIDE_FOV = 35;  // degrees, vertical, of the camera while the arms stand side by side
  let playing = false, lastWall = null, syncing = false;

  function bytesOf(b64) {
    const bin = atob(b64);
    const out = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
    return out;
  }

  async function gunzip(b64) {
    const stream = new Blob([bytesOf(b64)]).stream().pipeThrough(new DecompressionStream("gzip"));
    return new Uint8Array(await new Response(stream).arrayBuffer());
  }

  async function loadScene() {
    const el = document.getElementById("af-scene");
    if (!el) return;
    const bytes = await gunzip(el.textContent.trim());
    const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
    for (let off = 0; off < bytes.length;) {
      const n = view.getUint32(off, true);
      off += 4;
      viewer.handle_command_bytearray(bytes.slice(off, off + n));  // a copy: typed arrays inside need alignment
      off += n;
      if (n > 50000) {  // a big mesh: let the page respond, without drawing a half-loaded scene (slow in software GL)
        viewer.needs_render = false;
        await new Promise((resolve) => setTimeout(resolve, 0));
      }
    }
  }

  function fitPane() {  // the 3D canvas as large as its pane (Meshcat's default: the window's height)
    const pane = document.getElementById("meshcat-pane");
    viewer.set_3d_pane_size(pane.clientWidth, pane.clientHeight);
  }

  function nodeObjects(which) {
    return R.data.nodes.map((name) => viewer.scene_tree.find(["afcontrol", which, name]).object);
  }

  function applyPoses(objects, flat, frame) {
    const G = objects.length;
    for (let g = 0; g < G; g++) {
      const k = (frame * G + g) * 7;
      objects[g].position.set(flat[k], flat[k + 1], flat[k + 2]);
      objects[g].quaternion.set(flat[k + 3], flat[k + 4], flat[k + 5], flat[k + 6]);
    }
  }

  function fmt(t) { return t.toFixed(3); }

  // Side by side: every run's arm (and ghost) in one scene, next to each other along the camera's horizontal
  // screen axis, each labelled; the copies share the meshes and materials of the scene's one arm (three.js clone).
  function sideExtent(right) {  // range of the geometry origins along `right` (all runs, frames), and their reach
    let lo = Infinity, hi = -Infinity, reach = 0, top = 0;
    for (const run of R.data.runs) {
      for (const flat of [run.poses.robot, run.poses.ghost]) {
        for (let k = 0; k < flat.length; k += 7) {
          const x = flat[k], y = flat[k + 1], z = flat[k + 2];
          if (!Number.isFinite(x + y + z)) continue;  // a pose the run could not compute
          const p = x * right.x + y * right.y;
          lo = Math.min(lo, p); hi = Math.max(hi, p);
          reach = Math.max(reach, Math.hypot(x, y, z)); top = Math.max(top, z);
        }
      }
    }
    return {lo: lo, hi: hi, reach: Math.max(reach, 0.1), top: top};
  }

  function labelSprite(THREE, text, kind, height) {
    const canvas = document.createElement("canvas");
    const ctx = canvas.getContext("2d");
    const font = "bold 44px system-ui, sans-serif";
    ctx.font = font;
    canvas.width = Math.ceil(ctx.measureText(text).width) + 28;
    canvas.height = 64;
    ctx.font = font;
    ctx.fillStyle = {ok: "#dff3e3", warn: "#fff1c2", failed: "#fbd5d5"}[kind] || "#ffffff";
    ctx.fillRect(0, 0, canvas.width, canvas.height);
    ctx.fillStyle = "#222222";
    ctx.textBaseline = "middle";
    ctx.fillText(text, 14, 34);
    const sprite = new THREE.Sprite(new THREE.SpriteMaterial({map: new THREE.CanvasTexture(canvas), depthTest: false}));
    sprite.scale.set(height * canvas.width / canvas.height, height, 1);
    sprite.renderOrder = 10;
    sprite.userData.text = text;
    return sprite;
  }

  function buildSide() {
    const THREE = MeshCat.THREE, D = R.data;
    const root = viewer.scene_tree.find(["afcontrol"]).object;
    const frame = root.parent;  // the scene's z-up frame, where "afcontrol" hangs
    viewer.scene.updateMatrixWorld(true);  // the camera's pose as drawn now
    const view = new THREE.Vector3();
    viewer.camera.getWorldDirection(view);
    const right = new THREE.Vector3().crossVectors(view, new THREE.Vector3(0, 1, 0));
    right.applyQuaternion(frame.getWorldQuaternion(new THREE.Quaternion()).invert());
    right.z = 0;
    if (right.lengthSq() < 1e-12) right.set(0, 1, 0);
    right.normalize();
    const ext = sideExtent(right);
    const spacing = (ext.hi - ext.lo) + 0.3 * ext.reach;
    const group = new THREE.Group();
    group.name = "af-side-by-side";
    const n = D.runs.length, arms = [];
    D.runs.forEach((run, i) => {
      const arm = new THREE.Group();
      const shift = (i - (n - 1) / 2) * spacing;
      arm.position.set(right.x * shift, right.y * shift, 0);
      arm.name = `af-arm-${i}`;
      const copy = (objects) => objects.map((o) => { const c = o.clone(true); arm.add(c); return c; });
      const label = labelSprite(THREE, run.label, run.status.kind, 0.07 * ext.reach);
      label.position.set(0, 0, ext.top + 0.12 * ext.reach);
      arm.add(label);
      arms.push({group: arm, robot: copy(R.robot), ghost: copy(R.ghost), label: label, offset: [arm.position.x,
                 arm.position.y, 0]});
      group.add(arm);
    });
    group.visible = false;
    frame.add(group);
    const span = (n - 1) * spacing + (ext.hi - ext.lo) + 0.3 * ext.reach;  // the row of arms, with a margin
    R.side = {group: group, arms: arms, spacing: spacing, span: span};
  }

  function setLayout(which) {
    if (!R.ready || !document.getElementById("af-layout") || (which !== "side" && which !== "one")) return;
    if (which === "side" && !R.side) buildSide();  // built on first use: the copies cost nothing before
    if (!R.side) return;
    const cam = viewer.camera, target = viewer.controls.target;
    if (which === "side" && R.layout !== "side") {
      R.side.camera = cam.position.clone();
      R.side.fov = cam.fov;
      const tan = (deg) => Math.tan(deg * Math.PI / 360);  // of half the angle
      const dist = cam.position.distanceTo(target) * tan(cam.fov) / tan(SIDE_FOV);  // the same view, narrower
      cam.fov = SIDE_FOV;  // a narrower lens from further away: the arms at the ends are seen as the middle one
      cam.position.sub(target).multiplyScalar(dist / cam.position.distanceTo(target)).add(target);
      const half = Math.atan(Math.tan(cam.fov * Math.PI / 360) * cam.aspect);  // horizontal half angle
      const need = 0.6 * R.side.span / Math.tan(half);  // the row of arms fills about 5/6 of the width
      if (need > dist) cam.position.sub(target).multiplyScalar(need / dist).add(target);
    } else if (which === "one" && R.layout === "side" && R.side.camera) {
      cam.position.copy(R.side.camera);
      cam.fov = R.side.fov;
    }
    cam.updateProjectionMatrix();
    R.layout = which;
    R.side.group.visible = which === "side";
    viewer.scene_tree.find(["afcontrol"]).object.visible = which !== "side";
    const sel = document.getElementById("af-layout");
    if (sel) sel.value = which;
    setTime(R.time);
  }

  function setTime(t, from) {
    const D = R.data, run = D.runs[R.run];
    t = Math.min(Math.max(Number(t), D.t0), D.t1);
    R.time = t;
    const F = run.poses.frames;
    const frame = Math.min(Math.max(Math.round((t - D.t0) * D.fps), 0), F - 1);
    R.frame = frame;
    if (R.robot.length) applyPoses(R.robot, run.poses.robot, frame);
    if (R.ghost.length) applyPoses(R.ghost, run.poses.ghost, frame);
    if (R.layout === "side") {
      R.side.arms.forEach((arm, i) => {
        const poses = D.runs[i].poses;
        const f = Math.min(Math.max(Math.round((t - D.t0) * D.fps), 0), poses.frames - 1);
        applyPoses(arm.robot, poses.robot, f);
        if (arm.ghost.length) applyPoses(arm.ghost, poses.ghost, f);
      });
    }
    viewer.set_dirty();
    const bar = document.getElementById("af-scrub");
    if (from !== "scrub") bar.value = String(t);
    document.getElementById("af-time").textContent = `t = ${fmt(t)} s`;
    const frameT = D.t0 + frame / D.fps;
    document.getElementById("af-frame").textContent =
      frameT < t - 1.5 / D.fps ? `(the run stopped at ${fmt(D.t0 + (F - 1) / D.fps)} s)` : "";
    for (const u of R.plots) moveCursor(u);
  }

  function moveCursor(u) {
    const line = u.afCursor;
    const x = u.valToPos(R.time, "x");
    const inside = R.time >= u.scales.x.min && R.time <= u.scales.x.max;
    line.style.display = inside ? "block" : "none";
    line.style.left = `${x}px`;
    line.dataset.time = String(R.time);
  }

  function plotWidth() {
    return Math.max(320, document.getElementById("af-plots").clientWidth - 8);
  }

  function padded(u, min, max) {  // points at the ends of the axis stay clickable
    const pad = (max - min) * 0.06 || Math.abs(min) * 0.1 || 1;
    return [min - pad, max + pad];
  }

  function makePlot(spec, container, opts) {
    const box = document.createElement("div");
    box.className = "af-plot";
    box.dataset.plot = spec.id;
    container.appendChild(box);
    const series = [{label: "t (s)", value: (u, v) => v == null ? "" : v.toFixed(4)}];
    for (const s of spec.series) {
      series.push({label: s.label, stroke: s.color < 0 ? "#000000" : COLORS[s.color % COLORS.length], width: s.style === "dash" ? 1.3 : 1.1,
                   dash: s.style === "dash" ? [6, 4] : undefined, spanGaps: false,
                   points: opts && opts.points ? {show: true, size: 6} : {show: false},
                   paths: opts && opts.points ? () => null : undefined,
                   value: (u, v) => v == null ? "–" : v.toPrecision(5)});
    }
    const u = new uPlot({
      title: spec.title, width: plotWidth(), height: 230,
      scales: {x: opts && opts.points ? {time: false, range: padded} : {time: false},
               y: opts && opts.log ? {distr: 3} : {}},
      series: series,
      axes: [{label: spec.xlabel || "t (s)"},
             {label: spec.unit, size: 70, values: (u, vals) => vals.map((v) => v == null ? "" : +v.toPrecision(3))}],
      cursor: {sync: {key: opts && opts.nosync ? "af-own-" + spec.id : "af"}, drag: {x: true, y: false}},
      legend: {live: true},
      hooks: {setScale: [(u, key) => { if (key === "x") { if (u.afCursor) moveCursor(u); syncX(u); } }]},
    }, [spec.x, ...spec.series.map((s) => s.values)], box);
    u.afSpec = spec;
    const line = document.createElement("div");
    line.className = "af-cursor";
    if (opts && opts.points) line.style.display = "none";  // not a time axis
    u.over.appendChild(line);
    u.afCursor = line;
    let downX = null;
    u.over.addEventListener("mousedown", (e) => { downX = e.clientX; });
    u.over.addEventListener("click", (e) => {
      if (downX !== null && Math.abs(e.clientX - downX) > 3) return;  // a drag zooms, a click seeks
      if (opts && opts.onClick) opts.onClick(u, e);
      else setTime(u.posToVal(e.offsetX, "x"));
    });
    return u;
  }

  function syncX(src) {
    if (syncing || !src.afTime) return;
    syncing = true;
    for (const u of R.plots) {
      if (u !== src && u.afTime) u.setScale("x", {min: src.scales.x.min, max: src.scales.x.max});
    }
    syncing = false;
  }

  function buildPlots() {
    for (const u of R.plots) u.destroy();
    R.plots = [];
    const box = document.getElementById("af-plots");
    box.innerHTML = "";
    const D = R.data;
    if (D.overview) {
      const u = makePlot(D.overview, box);
      u.afTime = true;
      R.plots.push(u);
    }
    for (const spec of D.runs[R.run].plots) {
      const u = makePlot(spec, box);
      u.afTime = true;
      R.plots.push(u);
    }
  }

  function selectRun(i) {
    const D = R.data;
    R.run = Math.min(Math.max(Number(i), 0), D.runs.length - 1);
    const run = D.runs[R.run];
    const sel = document.getElementById("af-run");
    if (sel) sel.value = String(R.run);
    const badge = document.getElementById("af-status");
    badge.className = `af-badge af-${run.status.kind}`;
    badge.textContent = `${run.label}: ${run.status.text}`;
    buildPlots();
    setTime(R.time);
  }

  function tick(now) {
    if (!playing) return;
    const D = R.data;
    const dt = lastWall === null ? 0 : (now - lastWall) / 1000;
    lastWall = now;
    const speed = Number(document.getElementById("af-speed").value) || 1;
    let t = R.time + dt * speed;
    if (t >= D.t1) { t = D.t1; setPlaying(false); }
    setTime(t);
    if (playing) requestAnimationFrame(tick);
  }

  function setPlaying(on) {
    const D = R.data;
    playing = on;
    document.getElementById("af-play").textContent = on ? "❚❚ pause" : "▶ play";
    if (on) {
      if (R.time >= D.t1) setTime(D.t0);
      lastWall = null;
      requestAnimationFrame(tick);
    }
  }

  function buildControls() {
    const D = R.data;
    const bar = document.getElementById("af-scrub");
    bar.min = String(D.t0);
    bar.max = String(D.t1);
    bar.step = String(1 / (D.fps * 4));
    bar.addEventListener("input", () => setTime(Number(bar.value), "scrub"));
    document.getElementById("af-play").addEventListener("click", () => setPlaying(!playing));
    const sel = document.getElementById("af-run");
    if (sel) sel.addEventListener("change", () => selectRun(sel.value));
    for (const a of document.querySelectorAll("[data-run]")) {
      a.addEventListener("click", (e) => {
        e.preventDefault();
        selectRun(a.dataset.run);
        document.getElementById("af-viewer").scrollIntoView({behavior: "instant", block: "start"});
      });
    }
    window.addEventListener("resize", () => { for (const u of R.plots.concat(R.extra)) u.setSize({width: plotWidth(), height: 230}); });
  }

  function buildSweep() {
    R.extra = [];
    const S = R.data.sweep;
    if (!S) return;
    const box = document.getElementById("af-sweep-plots");
    const info = document.getElementById("af-member");
    for (const spec of S.plots) {
      const u = makePlot(spec, box, {points: true, log: true, nosync: true, onClick: (u, e) => {
        let best = null;
        for (let i = 1; i < u.series.length; i++) {
          if (!u.series[i].show) continue;
          const ys = u.data[i];
          for (let k = 0; k < ys.length; k++) {
            if (ys[k] == null) continue;
            const dx = u.valToPos(u.data[0][k], "x") - e.offsetX, dy = u.valToPos(ys[k], "y") - e.offsetY;
            const d = dx * dx + dy * dy;
            if (best === null || d < best.d) best = {d: d, member: spec.members[i - 1][k]};
          }
        }
        if (best !== null && best.d < 400) showMember(best.member, info);
      }});
      R.extra.push(u);
    }
  }

  function showMember(m, info) {
    const S = R.data.sweep;
    const row = S.members[String(m)];
    info.innerHTML = "";
    const h = document.createElement("div");
    h.textContent = `member ${m}: ${row.text}`;
    info.appendChild(h);
    R.member = m;
    if (row.run !== null && row.run !== undefined) {
      const a = document.createElement("a");
      a.href = "#af-viewer";
      a.textContent = "▶ show its replay";
      a.addEventListener("click", (e) => { e.preventDefault(); selectRun(row.run);
        document.getElementById("af-viewer").scrollIntoView({behavior: "instant"}); });
      info.appendChild(a);
    } else {
      const s = document.createElement("div");
      s.textContent = `no replay embedded (size budget); rerun it with: ${row.command}`;
      info.appendChild(s);
    }
  }

  async function main() {
    try {
      const t0 = performance.now();
      R.timings = {start: t0};
      const raw = await gunzip(document.getElementById("af-data").textContent.trim());
      R.data = JSON.parse(new TextDecoder().decode(raw));
      const block = await gunzip(document.getElementById("af-poses").textContent.trim());
      const numbers = new Float32Array(block.buffer, block.byteOffset, block.byteLength / 4);
      for (const run of R.data.runs) {  // [start, count] into the block -> the run's own views of it
        for (const which of ["robot", "ghost"]) {
          const [start, count] = run.poses[which];
          run.poses[which] = numbers.subarray(start, start + count);
        }
      }
      R.timings.data = performance.now();  // the page's data unpacked and parsed
      R.robot = [];
      R.ghost = [];
      R.extra = [];
      buildControls();
      buildSweep();
      R.time = R.data.t0;
      selectRun(0);
      R.timings.interactive = performance.now();  // controls and plots work; the scene follows
      R.interactive = true;
      await new Promise((resolve) => setTimeout(resolve, 0));
      await loadScene();
      R.timings.scene = performance.now();  // the meshes decoded and handed to Meshcat
      R.robot = nodeObjects("robot");
      R.ghost = R.data.ghost ? nodeObjects("ghost") : [];
      const layout = document.getElementById("af-layout");
      if (layout) {
        layout.disabled = false;
        layout.addEventListener("change", () => setLayout(layout.value));
      }
      R.setLayout = setLayout;
      fitPane();
      window.addEventListener("resize", fitPane);  // after Meshcat's own listener, which sizes to the window
      setTime(R.time);
      R.timings.ready = performance.now();
      R.timings.setup = R.timings.ready - t0;
      R.ready = true;
      document.body.classList.add("af-ready");
    } catch (err) {
      R.errors.push(String(err && err.stack || err));
      const box = document.getElementById("af-error");
      box.style.display = "block";
      box.textContent = `This page could not be set up: ${err}. It needs a browser with DecompressionStream ` +
        `(Chrome/Edge 80+, Firefox 113+, Safari 16.4+).`;
    }
  }

  if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", main);
  else main();
})();
