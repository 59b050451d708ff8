// planner.view: the page's viewer. It reads three.js and the motion's data from the page itself
// (gzip + base64 blobs, see planner/view/page.py), builds the arm, the scene and the hand's path,
// and plays the precomputed joint poses: each frame only sets matrices.
const $ = (id) => document.getElementById(id);

async function inflate(id) {
  const text = $(id).textContent.trim();
  const bytes = Uint8Array.from(atob(text), (c) => c.charCodeAt(0));
  const stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("gzip"));
  return new Uint8Array(await new Response(stream).arrayBuffer());
}

function unpack(bytes) {
  const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  const length = view.getUint32(0, true);
  const header = JSON.parse(new TextDecoder().decode(bytes.subarray(4, 4 + length)));
  const base = bytes.byteOffset + 4 + length;
  const arrays = header.arrays.map((a) => {
    const buffer = bytes.buffer.slice(base + a.offset, base + a.offset + 4 * a.count);
    return a.type === "f4" ? new Float32Array(buffer) : new Uint32Array(buffer);
  });
  return { header, arrays };
}

function geometryOf(THREE, item, arrays, meshes) {
  const d = item.dims;
  let g;
  if (item.kind === "box") g = new THREE.BoxGeometry(d[0], d[1], d[2]);
  else if (item.kind === "sphere") g = new THREE.SphereGeometry(d[0], 32, 16);
  else if (item.kind === "cylinder") g = new THREE.CylinderGeometry(d[0], d[0], d[1], 32).rotateX(Math.PI / 2);
  else if (item.kind === "capsule") g = new THREE.CapsuleGeometry(d[0], d[1], 8, 24).rotateX(Math.PI / 2);
  else {
    const mesh = meshes[item.mesh];
    g = new THREE.BufferGeometry();
    g.setAttribute("position", new THREE.BufferAttribute(arrays[mesh.vertices], 3));
    g.setIndex(new THREE.BufferAttribute(arrays[mesh.faces], 1));
  }
  return g;
}

function materialOf(THREE, rgba) {
  const color = new THREE.Color().setRGB(rgba[0], rgba[1], rgba[2], THREE.SRGBColorSpace);
  const opaque = rgba[3] >= 1;
  return new THREE.MeshStandardMaterial({
    color, flatShading: true, roughness: 0.6, metalness: 0.05, side: THREE.DoubleSide,
    transparent: !opaque, opacity: rgba[3], depthWrite: opaque,
  });
}

function setRows(matrix, a, offset) {  // a 3 × 4 row-major block: the rotation's rows, then t
  matrix.set(a[offset], a[offset + 1], a[offset + 2], a[offset + 3],
             a[offset + 4], a[offset + 5], a[offset + 6], a[offset + 7],
             a[offset + 8], a[offset + 9], a[offset + 10], a[offset + 11], 0, 0, 0, 1);
}

async function main() {
  if (typeof DecompressionStream === "undefined") throw new Error("this browser lacks DecompressionStream");
  const code = await inflate("three-js");
  const THREE = await import(URL.createObjectURL(new Blob([code], { type: "text/javascript" })));
  const { header, arrays } = unpack(await inflate("motion-data"));
  const n = header.joints, m = n + (header.bodies || 0), F = header.frames;  // m: the arm's frames, then the grasped object's
  const poses = arrays[header.poses], times = arrays[header.times], hand = arrays[header.hand];

  const container = $("view");
  const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  renderer.setSize(container.clientWidth, container.clientHeight);
  container.appendChild(renderer.domElement);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0xf4f5f7);

  const arm = new THREE.Group(), world = new THREE.Group();
  scene.add(arm, world);
  const frames = [];  // frames[j]: the group of joint frame j (0: the base); j > n: a carried object's
  for (let j = 0; j <= m; j++) {
    const g = new THREE.Group();
    g.matrixAutoUpdate = false;
    frames.push(g);
    (j <= n ? arm : world).add(g);
  }
  const objects = header.items.map((item) => {
    const mesh = new THREE.Mesh(geometryOf(THREE, item, arrays, header.meshes), materialOf(THREE, item.color));
    mesh.matrixAutoUpdate = false;
    mesh.matrix.fromArray(item.pose).transpose();  // the pose is row-major
    (item.joint < 0 ? world : frames[item.joint]).add(mesh);
    return mesh;
  });
  const path = new THREE.BufferGeometry();
  path.setAttribute("position", new THREE.BufferAttribute(hand, 3));
  world.add(new THREE.Line(path, new THREE.LineBasicMaterial({ color: 0xd9480f })));

  let frame = 0, dirty = true;
  function setFrame(f) {
    frame = Math.max(0, Math.min(F - 1, Math.round(f)));
    for (let j = 1; j <= m; j++) {
      setRows(frames[j].matrix, poses, (frame * m + j - 1) * 12);
      frames[j].matrixWorldNeedsUpdate = true;
    }
    $("slider").value = String(frame);
    $("time").textContent = `t = ${(times[frame] - times[0]).toFixed(3)} / ${header.duration.toFixed(3)} s`;
    dirty = true;
  }

  // camera: the whole motion and the scene in view, z up
  setFrame(0);
  scene.updateMatrixWorld(true);
  const box = new THREE.Box3().setFromObject(scene);
  for (let k = 0; k < hand.length; k += 3) box.expandByPoint(new THREE.Vector3(hand[k], hand[k + 1], hand[k + 2]));
  const sphere = box.getBoundingSphere(new THREE.Sphere());
  const radius = Math.max(sphere.radius, 0.05);
  const camera = new THREE.PerspectiveCamera(40, container.clientWidth / container.clientHeight, radius / 100, radius * 100);
  camera.up.set(0, 0, 1);
  const target = sphere.center.clone();
  // seen from the side of the line from the arm's base to the scene (both in view), else from the front right
  let azimuth = -0.9;
  if (header.items.some((item) => item.joint < 0)) {
    const objects = new THREE.Box3();
    world.children.forEach((child) => { if (child.isMesh) objects.expandByObject(child); });
    const toward = objects.getCenter(new THREE.Vector3());
    if (Math.hypot(toward.x, toward.y) > 1e-3) azimuth = Math.atan2(toward.y, toward.x) - 1.2;
  }
  // far enough that the bounding sphere fits the narrower half-angle of view, with 10 % to spare (the
  // bar over the bottom of the page); at 0.8 of it an upright Panda or iiwa lost its hand and base
  const half = Math.min((20 * Math.PI) / 180, Math.atan(camera.aspect * Math.tan((20 * Math.PI) / 180)));
  const orbit = { azimuth, elevation: 0.45, distance: (1.1 * radius) / Math.sin(half) };
  function place() {
    const c = Math.cos(orbit.elevation);
    camera.position.set(target.x + orbit.distance * c * Math.cos(orbit.azimuth),
                        target.y + orbit.distance * c * Math.sin(orbit.azimuth),
                        target.z + orbit.distance * Math.sin(orbit.elevation));
    camera.lookAt(target);
    dirty = true;
  }
  place();
  scene.add(new THREE.HemisphereLight(0xffffff, 0x8a8f98, 1.6));
  const sun = new THREE.DirectionalLight(0xffffff, 2.2);
  sun.position.set(0.4, -0.3, 1);
  camera.add(sun);
  scene.add(camera);
  const grid = new THREE.GridHelper(2 * Math.ceil(2 * radius), 2 * Math.ceil(2 * radius) * 5, 0xb8bec8, 0xdde1e6);
  grid.rotateX(Math.PI / 2);
  grid.position.set(Math.round(target.x), Math.round(target.y), 0);
  scene.add(grid);

  // mouse: drag to turn, shift-drag or right-drag to pan, wheel to zoom
  const canvas = renderer.domElement;
  let drag = null;
  canvas.addEventListener("contextmenu", (e) => e.preventDefault());
  canvas.addEventListener("pointerdown", (e) => {
    drag = { x: e.clientX, y: e.clientY, pan: e.button === 2 || e.shiftKey };
    canvas.setPointerCapture(e.pointerId);
  });
  canvas.addEventListener("pointerup", () => { drag = null; });
  canvas.addEventListener("pointermove", (e) => {
    if (!drag) return;
    const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
    drag.x = e.clientX; drag.y = e.clientY;
    if (drag.pan) {
      const scale = (2 * orbit.distance * Math.tan((20 * Math.PI) / 180)) / canvas.clientHeight;
      const right = new THREE.Vector3().setFromMatrixColumn(camera.matrixWorld, 0);
      const up = new THREE.Vector3().setFromMatrixColumn(camera.matrixWorld, 1);
      target.addScaledVector(right, -dx * scale).addScaledVector(up, dy * scale);
    } else {
      orbit.azimuth -= dx * 0.008;
      orbit.elevation = Math.max(-1.5, Math.min(1.5, orbit.elevation + dy * 0.008));
    }
    place();
  });
  canvas.addEventListener("wheel", (e) => {
    e.preventDefault();
    orbit.distance *= Math.exp(e.deltaY * 0.001);
    place();
  }, { passive: false });
  window.addEventListener("resize", () => {
    renderer.setSize(container.clientWidth, container.clientHeight);
    camera.aspect = container.clientWidth / container.clientHeight;
    camera.updateProjectionMatrix();
    dirty = true;
  });

  // playback: play, pause, scrub
  const slider = $("slider"), button = $("play");
  slider.max = String(F - 1);
  let playing = false, wall0 = 0, time0 = 0;
  function pause() { playing = false; button.textContent = "Play"; }
  button.addEventListener("click", () => {
    if (playing) { pause(); return; }
    if (frame >= F - 1) setFrame(0);
    playing = true; button.textContent = "Pause";
    wall0 = performance.now(); time0 = times[frame] - times[0];
  });
  slider.addEventListener("input", () => { pause(); setFrame(Number(slider.value)); });
  window.addEventListener("keydown", (e) => { if (e.code === "Space") { e.preventDefault(); button.click(); } });

  $("details").textContent = header.details;
  $("clearance").textContent = header.clearance;
  function loop(now) {
    if (playing) {
      const t = time0 + (now - wall0) / 1000;
      const span = times[F - 1] - times[0];
      setFrame(span > 0 ? (Math.min(t, span) / span) * (F - 1) : 0);
      if (t >= span) pause();
    }
    if (dirty) { renderer.render(scene, camera); dirty = false; }
    requestAnimationFrame(loop);
  }
  requestAnimationFrame(loop);

  function screenBox(object) {  // the object's bounding box projected on the page [CSS px]
    object.updateWorldMatrix(true, true);  // its parents' frames too, as set by the last setFrame
    const b = new THREE.Box3().setFromObject(object), r = canvas.getBoundingClientRect();
    let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
    for (let k = 0; k < 8; k++) {
      const p = new THREE.Vector3(k & 1 ? b.max.x : b.min.x, k & 2 ? b.max.y : b.min.y, k & 4 ? b.max.z : b.min.z).project(camera);
      const x = r.left + ((p.x + 1) / 2) * r.width, y = r.top + ((1 - p.y) / 2) * r.height;
      x0 = Math.min(x0, x); y0 = Math.min(y0, y); x1 = Math.max(x1, x); y1 = Math.max(y1, y);
    }
    return { left: x0, top: y0, right: x1, bottom: y1 };
  }

  // for tests and scripts: the current frame, the arm's and an item's box on screen, an item's world matrix
  window.plannerView = {
    ready: true, frames: F, frame: () => frame, setFrame, render: () => renderer.render(scene, camera),
    items: header.items.map((item) => ({ name: item.name, joint: item.joint, kind: item.kind })),
    itemMatrix: (i) => { objects[i].updateWorldMatrix(true, false); return Array.from(objects[i].matrixWorld.elements); },
    armBox: () => screenBox(arm),
    itemBox: (i) => screenBox(objects[i]),
  };
}

main().catch((err) => {
  const box = $("error");
  box.textContent = `The view cannot be shown: ${err && err.message ? err.message : err}`;
  box.style.display = "block";
  window.plannerView = { ready: false, error: String(err && err.message ? err.message : err) };
});
