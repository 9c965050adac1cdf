"""The interactive 3D view of ``showme run``'s page: the mesh and the camera path, in three.js.

Opens from disk with no server and no network: three.js (vendored, ``showme/assets/three``) and the
scene (``scene.js``: the mesh's vertices, faces and colours and the camera path, base64 in one
JavaScript object) are copied into ``OUT/viewer/`` and loaded by plain ``<script src>`` tags (a page
opened from ``file://`` may not load ES modules or fetch ``mesh.glb``). The mesh is the delivered one,
thinned by vertex clustering to at most ``max_faces`` faces for the browser.

After its first frame the viewer writes what it drew into the page (``data-`` attributes of the
view's element: how many of the canvas's pixels differ from the background, and whether every image
of the page loaded), so a headless browser can check that the view is not blank.
"""

from __future__ import annotations

import base64
import json
import shutil
from importlib import resources
from pathlib import Path

import numpy as np

from showme.outputs import write_text

VIEWER_DIR = "viewer"
THREE_FILES = ("three.min.js", "OrbitControls.js", "LICENSE")
MAX_FACES = 150_000
MAX_FRUSTUMS = 40


def cluster_decimate(vertices: np.ndarray, faces: np.ndarray, max_faces: int,
                     colours: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """A mesh thinned to at most ``max_faces`` faces by vertex clustering: vertices merged per cell of
    a grid (their mean, and their mean colour), faces whose corners merged dropped, duplicates removed.

    ``vertices`` ``Vx3``, ``faces`` ``Fx3`` int, ``colours`` ``Vx3`` uint8 or ``None``; returns the same.
    """
    vertices, faces = np.asarray(vertices, float), np.asarray(faces, np.int64)
    if len(faces) <= max_faces:
        return vertices, faces, colours
    lo, hi = vertices.min(0), vertices.max(0)
    extent = float(np.max(hi - lo)) or 1.0
    # faces scale with the square of the cells per side: start from the ratio, shrink until it fits
    cells = max(8, int(np.sqrt(max_faces / 2.0)))
    while True:
        key = np.floor((vertices - lo) / extent * cells).astype(np.int64)
        _, inverse = np.unique(key, axis=0, return_inverse=True)
        inverse = inverse.ravel()
        f = inverse[faces]
        f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
        _, first = np.unique(np.sort(f, axis=1), axis=0, return_index=True)
        f = f[np.sort(first)]
        if len(f) <= max_faces or cells <= 8:
            break
        cells = int(cells * 0.8)
    n = int(inverse.max()) + 1
    counts = np.bincount(inverse, minlength=n)[:, None]
    verts = np.stack([np.bincount(inverse, vertices[:, k], n) for k in range(3)], 1) / counts
    cols = None
    if colours is not None:
        c = np.asarray(colours, float)[:, :3]
        cols = (np.stack([np.bincount(inverse, c[:, k], n) for k in range(3)], 1) / counts).round().astype(np.uint8)
    return verts, f, cols


def camera_geometry(poses: dict, size: float, max_frustums: int = MAX_FRUSTUMS) -> tuple[np.ndarray, np.ndarray]:
    """The camera path and a few camera pyramids in the object frame (the mesh's).

    ``poses``: frame id -> ``cam_from_obj`` ``4x4`` (``None`` for a frame without a pose), in frame
    order; ``size``: the pyramids' depth (units of the poses). Returns the centres ``Nx3`` of the posed
    frames in order, and line segments ``Sx2x3`` (each pyramid's 8 edges, for up to ``max_frustums``
    frames spread over the path).
    """
    posed = [np.asarray(T, float) for T in poses.values() if T is not None]
    if not posed:
        return np.zeros((0, 3)), np.zeros((0, 2, 3))
    centres = np.array([-T[:3, :3].T @ T[:3, 3] for T in posed])
    segs = []
    for k in np.unique(np.linspace(0, len(posed) - 1, min(max_frustums, len(posed))).round().astype(int)):
        R, C = posed[k][:3, :3], centres[k]
        corners = [C + R.T @ (np.array([x, y, 1.0]) * size) for x, y in ((-0.6, -0.4), (0.6, -0.4), (0.6, 0.4),
                                                                          (-0.6, 0.4))]
        for a in range(4):
            segs.append((C, corners[a]))
            segs.append((corners[a], corners[(a + 1) % 4]))
    return centres, np.array(segs)


def _b64(a: np.ndarray) -> str:
    return base64.b64encode(np.ascontiguousarray(a).tobytes()).decode("ascii")


def write_viewer(out: Path, mesh, poses: dict, units: str, max_faces: int = MAX_FACES) -> dict:
    """Copy three.js and write ``out/viewer/scene.js`` for ``mesh`` (a trimesh) and the camera path of
    ``poses``; returns a summary (faces shown, cameras drawn, units)."""
    vdir = out / VIEWER_DIR
    vdir.mkdir(parents=True, exist_ok=True)
    assets = resources.files("showme") / "assets" / "three"
    for name in THREE_FILES:
        with resources.as_file(assets / name) as src:
            shutil.copyfile(src, vdir / (name if name != "LICENSE" else "LICENSE-three.txt"))
    colours = None
    vc = getattr(mesh.visual, "vertex_colors", None)
    if vc is not None and len(vc) == len(mesh.vertices):
        colours = np.asarray(vc)[:, :3].astype(np.uint8)
    verts, faces, colours = cluster_decimate(np.asarray(mesh.vertices), np.asarray(mesh.faces), max_faces, colours)
    extent = float(np.max(np.ptp(verts, axis=0))) if len(verts) else 1.0
    centres, segs = camera_geometry(poses, 0.15 * extent)
    scene = {"positions": _b64(verts.astype(np.float32)), "faces": _b64(faces.astype(np.uint32)),
             "colours": None if colours is None else _b64(colours), "path": _b64(centres.astype(np.float32)),
             "frustums": _b64(segs.reshape(-1, 3).astype(np.float32)), "units": units,
             "centre": verts.mean(0).tolist() if len(verts) else [0, 0, 0], "extent": extent}
    write_text(vdir / "scene.js", "window.SHOWME_SCENE = " + json.dumps(scene) + ";\n")
    return {"faces": int(len(faces)), "mesh_faces": int(len(mesh.faces)), "cameras": int(len(centres)),
            "units": units}


VIEW_HTML = """<div id="view3d" class="view3d" data-ready="0"></div>
<p class="hint">Drag to turn, scroll to zoom, right-drag to move. Grey: the mesh ({units}); blue: the camera
path around it, with the camera at some of its frames.</p>
<script src="viewer/three.min.js"></script>
<script src="viewer/OrbitControls.js"></script>
<script src="viewer/scene.js"></script>
<script>
(function () {
  var el = document.getElementById('view3d');
  var S = window.SHOWME_SCENE;
  if (!window.THREE || !S) { el.textContent = 'The 3D view could not load (viewer/ is missing).'; return; }
  function arr(s, T) {
    var bin = atob(s), buf = new Uint8Array(bin.length);
    for (var i = 0; i < bin.length; i++) buf[i] = bin.charCodeAt(i);
    return new T(buf.buffer);
  }
  var renderer;
  try { renderer = new THREE.WebGLRenderer({antialias: true, preserveDrawingBuffer: true}); }
  catch (e) { el.textContent = 'This browser cannot show WebGL: open mesh.glb in a 3D viewer instead.'; return; }
  var w = el.clientWidth || 800, h = el.clientHeight || 520;
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  renderer.setSize(w, h);
  el.appendChild(renderer.domElement);
  var scene = new THREE.Scene();
  scene.background = new THREE.Color(0xf2f2f2);
  var geo = new THREE.BufferGeometry();
  geo.setAttribute('position', new THREE.BufferAttribute(arr(S.positions, Float32Array), 3));
  if (S.colours) geo.setAttribute('color', new THREE.BufferAttribute(arr(S.colours, Uint8Array), 3, true));
  geo.setIndex(new THREE.BufferAttribute(arr(S.faces, Uint32Array), 1));
  geo.computeVertexNormals();
  var mat = new THREE.MeshStandardMaterial({vertexColors: !!S.colours, color: S.colours ? 0xffffff : 0xb4bcc8,
                                            roughness: 0.85, metalness: 0.0, side: THREE.DoubleSide});
  scene.add(new THREE.Mesh(geo, mat));
  var blue = new THREE.LineBasicMaterial({color: 0x2a6fdb});
  var path = new THREE.BufferGeometry();
  path.setAttribute('position', new THREE.BufferAttribute(arr(S.path, Float32Array), 3));
  scene.add(new THREE.Line(path, blue));
  var fr = new THREE.BufferGeometry();
  fr.setAttribute('position', new THREE.BufferAttribute(arr(S.frustums, Float32Array), 3));
  scene.add(new THREE.LineSegments(fr, new THREE.LineBasicMaterial({color: 0x6f9be8})));
  scene.add(new THREE.HemisphereLight(0xffffff, 0x555555, 0.9));
  var camera = new THREE.PerspectiveCamera(40, w / h, S.extent * 0.01, S.extent * 100);
  var light = new THREE.DirectionalLight(0xffffff, 0.6);
  camera.add(light);
  scene.add(camera);
  var c = new THREE.Vector3(S.centre[0], S.centre[1], S.centre[2]);
  // the first view looks at the mesh from the first camera's side, the image's up kept up
  var p = arr(S.path, Float32Array);
  var dir = p.length >= 3 ? new THREE.Vector3(p[0], p[1], p[2]).sub(c) : new THREE.Vector3(0, 0, -1);
  if (dir.length() < 1e-9) dir.set(0, 0, -1);
  var reach = S.extent * 1.2;  // the farthest camera from the mesh's centre: the view holds the path too
  for (var k = 0; k + 2 < p.length; k += 3) {
    reach = Math.max(reach, new THREE.Vector3(p[k], p[k + 1], p[k + 2]).distanceTo(c));
  }
  camera.up.set(0, -1, 0);
  camera.position.copy(c).add(dir.normalize().multiplyScalar(reach * 2.0));
  var controls = new THREE.OrbitControls(camera, renderer.domElement);
  controls.target.copy(c);
  controls.update();
  function render() { renderer.render(scene, camera); }
  controls.addEventListener('change', render);
  window.addEventListener('resize', function () {
    var w2 = el.clientWidth || w;
    camera.aspect = w2 / h; camera.updateProjectionMatrix(); renderer.setSize(w2, h); render();
  });
  render();
  // what was drawn, for a headless check: pixels that differ from the background
  var gl = renderer.getContext(), W = gl.drawingBufferWidth, H = gl.drawingBufferHeight;
  var px = new Uint8Array(W * H * 4);
  gl.readPixels(0, 0, W, H, gl.RGBA, gl.UNSIGNED_BYTE, px);
  var drawn = 0;
  for (var i = 0; i < px.length; i += 4) {
    if (Math.abs(px[i] - 242) + Math.abs(px[i + 1] - 242) + Math.abs(px[i + 2] - 242) > 24) drawn++;
  }
  el.dataset.drawnPixels = String(drawn);
  el.dataset.totalPixels = String(W * H);
  el.dataset.ready = '1';
})();
window.addEventListener('load', function () {
  var imgs = Array.prototype.slice.call(document.images);
  var bad = imgs.filter(function (im) { return !(im.complete && im.naturalWidth > 0); });
  var el = document.getElementById('view3d');
  el.dataset.images = String(imgs.length);
  el.dataset.brokenImages = bad.map(function (im) { return im.getAttribute('src'); }).join(' ');
});
</script>
"""


def view_html(units: str) -> str:
    """The page's 3D view (the element, the scripts and the hint under it)."""
    return VIEW_HTML.replace("{units}", units)
