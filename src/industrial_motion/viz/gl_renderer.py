"""The OSMesa OpenGL renderer of :mod:`industrial_motion.viz.snapshot` scenes: offscreen, no X server.

One :class:`OffscreenRenderer` holds one OpenGL 3.3 core context (Mesa's OSMesa, llvmpipe), its
framebuffers and shadow map, and is reused for every image: :meth:`OffscreenRenderer.render` turns a
RenderScene seen by a Camera into an (H, W, 3) uint8 array with 4x MSAA (and ``supersampling``
times the size, box-filtered down, when asked), a key light with a shadow map, a fill light and
hemispheric ambient light. All per-pixel work runs in the shaders; Python only assembles the
triangle soup (numpy) once per image.

OpenGL runs through OSMesa (``PYOPENGL_PLATFORM=osmesa``, Debian's libosmesa6): this module sets
that platform before importing PyOpenGL, so import it before anything else that imports ``OpenGL``.
"""
from __future__ import annotations

import os
import sys
import threading

_PLATFORM = "osmesa"
if "OpenGL" in sys.modules and os.environ.get("PYOPENGL_PLATFORM") != _PLATFORM:
    raise ImportError(
        "industrial_motion.viz.gl_renderer needs PYOPENGL_PLATFORM=osmesa, but OpenGL was already "
        f"imported with PYOPENGL_PLATFORM={os.environ.get('PYOPENGL_PLATFORM')!r}; import this "
        "module first or set the variable in the environment")
os.environ["PYOPENGL_PLATFORM"] = _PLATFORM

import ctypes  # noqa: E402

import numpy as np  # noqa: E402
from OpenGL import GL, osmesa  # noqa: E402

from industrial_motion.errors import InvalidInput  # noqa: E402
from industrial_motion.viz.meshes import sphere_mesh, tube_triangles  # noqa: E402
from industrial_motion.viz.snapshot import OPAQUE_ALPHA, RenderStyle, look_at  # noqa: E402

MARKER_SPHERE_STACKS = 12                     # latitude bands of a marker sphere (many per image)
SHADOW_MAP_SIZE = 1024                        # texels per side of the shadow depth map (2048: +0.1 s, no visible gain)
MSAA_SAMPLES = 4                              # multisample count of the colour buffer
FLOOR_CLEARANCE = 0.002                       # m, automatic floor height below the lowest shape


_VERTEX_SHADER = """
#version 330 core
layout(location = 0) in vec3 position;
layout(location = 1) in vec3 normal;
layout(location = 2) in vec4 color;
uniform mat4 view_proj;
uniform mat4 light_view_proj;
out vec3 v_position;
out vec3 v_normal;
out vec4 v_color;
out vec4 v_light_clip;
void main() {
    v_position = position;
    v_normal = normal;
    v_color = color;
    v_light_clip = light_view_proj * vec4(position, 1.0);
    gl_Position = view_proj * vec4(position, 1.0);
}
"""

_FRAGMENT_SHADER = """
#version 330 core
in vec3 v_position;
in vec3 v_normal;
in vec4 v_color;
in vec4 v_light_clip;
uniform vec3 eye;
uniform vec3 key_dir;        // direction towards the key light
uniform vec3 fill_dir;       // direction towards the fill light
uniform int unlit;
uniform int use_shadows;
uniform sampler2DShadow shadow_map;
out vec4 frag_color;

float shadow_factor(float ndotl) {
    if (use_shadows == 0) return 1.0;
    vec3 c = v_light_clip.xyz / v_light_clip.w * 0.5 + 0.5;
    if (c.x <= 0.0 || c.x >= 1.0 || c.y <= 0.0 || c.y >= 1.0 || c.z >= 1.0) return 1.0;
    float bias = max(0.0025 * (1.0 - ndotl), 0.0006);
    vec2 texel = 1.0 / vec2(textureSize(shadow_map, 0));
    float lit = 0.0;
    for (int dx = -1; dx <= 1; ++dx)      // 3 x 3 percentage-closer filter (5 x 5 costs 0.4 s more)
        for (int dy = -1; dy <= 1; ++dy)
            lit += texture(shadow_map, vec3(c.xy + vec2(dx, dy) * texel, c.z - bias));
    return lit / 9.0;
}

void main() {
    if (unlit == 1) { frag_color = v_color; return; }
    vec3 n = normalize(v_normal);
    vec3 v = normalize(eye - v_position);
    if (dot(n, v) < 0.0) n = -n;               // two-sided lighting for open meshes
    vec3 base = v_color.rgb;
    float hemi = 0.5 + 0.5 * n.z;
    vec3 ambient = base * mix(vec3(0.30, 0.29, 0.28), vec3(0.44, 0.46, 0.50), hemi);
    float nk = max(dot(n, key_dir), 0.0);
    float nf = max(dot(n, fill_dir), 0.0);
    float s = shadow_factor(nk);
    vec3 h = normalize(key_dir + v);
    float spec = pow(max(dot(n, h), 0.0), 48.0) * 0.35 * s * step(0.0, nk);
    float rim = pow(1.0 - max(dot(n, v), 0.0), 3.0) * 0.10;
    vec3 rgb = ambient + base * (0.68 * nk * s + 0.22 * nf) + vec3(spec + rim);
    frag_color = vec4(min(rgb, vec3(1.0)), v_color.a);
}
"""

_DEPTH_VERTEX_SHADER = """
#version 330 core
layout(location = 0) in vec3 position;
uniform mat4 light_view_proj;
void main() { gl_Position = light_view_proj * vec4(position, 1.0); }
"""

_DEPTH_FRAGMENT_SHADER = """
#version 330 core
void main() { }
"""


def _compile_program(vertex_src, fragment_src):
    prog = GL.glCreateProgram()
    shaders = []
    for src, kind in ((vertex_src, GL.GL_VERTEX_SHADER), (fragment_src, GL.GL_FRAGMENT_SHADER)):
        sh = GL.glCreateShader(kind)
        GL.glShaderSource(sh, src)
        GL.glCompileShader(sh)
        if not GL.glGetShaderiv(sh, GL.GL_COMPILE_STATUS):
            raise RuntimeError(f"shader compilation failed: {GL.glGetShaderInfoLog(sh).decode()}")
        GL.glAttachShader(prog, sh)
        shaders.append(sh)
    GL.glLinkProgram(prog)
    if not GL.glGetProgramiv(prog, GL.GL_LINK_STATUS):
        raise RuntimeError(f"shader link failed: {GL.glGetProgramInfoLog(prog).decode()}")
    for sh in shaders:
        GL.glDeleteShader(sh)
    return prog


def _ortho(half_w, half_h, near, far):
    m = np.eye(4)
    m[0, 0], m[1, 1] = 1.0 / half_w, 1.0 / half_h
    m[2, 2] = -2.0 / (far - near)
    m[2, 3] = -(far + near) / (far - near)
    return m


class OffscreenRenderer:
    """An OSMesa OpenGL 3.3+ context that renders :class:`RenderScene` objects to RGB arrays.

    One context per renderer; :meth:`render` may be called from any thread (calls are serialised
    and the context is made current on the calling thread). Close it with :meth:`close` or use it
    as a context manager.
    """

    def __init__(self):
        self._lock = threading.Lock()
        attrs = [osmesa.OSMESA_FORMAT, osmesa.OSMESA_RGBA, osmesa.OSMESA_DEPTH_BITS, 24,
                 osmesa.OSMESA_PROFILE, osmesa.OSMESA_CORE_PROFILE,
                 osmesa.OSMESA_CONTEXT_MAJOR_VERSION, 3, osmesa.OSMESA_CONTEXT_MINOR_VERSION, 3, 0]
        self._ctx = osmesa.OSMesaCreateContextAttribs(attrs, None)
        if not self._ctx:
            raise RuntimeError("OSMesaCreateContextAttribs failed: no OpenGL 3.3 core context from OSMesa "
                               "(is libosmesa6 installed?)")
        self._buffer = (ctypes.c_ubyte * 4)()  # the window-system buffer is unused: we draw into FBOs
        self._make_current()
        self._program = _compile_program(_VERTEX_SHADER, _FRAGMENT_SHADER)
        self._depth_program = _compile_program(_DEPTH_VERTEX_SHADER, _DEPTH_FRAGMENT_SHADER)
        self._vao = GL.glGenVertexArrays(1)
        self._vbo = GL.glGenBuffers(1)
        self._fbo_size = None
        self._shadow = None
        self.renderer_name = GL.glGetString(GL.GL_RENDERER).decode()

    # context -----------------------------------------------------------------------------
    def _make_current(self):
        if not osmesa.OSMesaMakeCurrent(self._ctx, self._buffer, GL.GL_UNSIGNED_BYTE, 1, 1):
            raise RuntimeError("OSMesaMakeCurrent failed")

    def close(self):
        """Destroy the OpenGL context."""
        with self._lock:
            if self._ctx is not None:
                osmesa.OSMesaDestroyContext(self._ctx)
                self._ctx = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # framebuffers ------------------------------------------------------------------------
    def _ensure_framebuffers(self, w, h):
        if self._fbo_size == (w, h):
            return
        if self._fbo_size is not None:
            GL.glDeleteFramebuffers(2, [self._msaa_fbo, self._resolve_fbo])
            GL.glDeleteRenderbuffers(3, [self._msaa_color, self._msaa_depth, self._resolve_color])
        self._msaa_fbo, self._resolve_fbo = GL.glGenFramebuffers(2)
        self._msaa_color, self._msaa_depth, self._resolve_color = GL.glGenRenderbuffers(3)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, self._msaa_color)
        GL.glRenderbufferStorageMultisample(GL.GL_RENDERBUFFER, MSAA_SAMPLES, GL.GL_RGBA8, w, h)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, self._msaa_depth)
        GL.glRenderbufferStorageMultisample(GL.GL_RENDERBUFFER, MSAA_SAMPLES, GL.GL_DEPTH_COMPONENT24, w, h)
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self._msaa_fbo)
        GL.glFramebufferRenderbuffer(GL.GL_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0, GL.GL_RENDERBUFFER, self._msaa_color)
        GL.glFramebufferRenderbuffer(GL.GL_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT, GL.GL_RENDERBUFFER, self._msaa_depth)
        self._check_fbo("multisample")
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, self._resolve_color)
        GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_RGBA8, w, h)
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self._resolve_fbo)
        GL.glFramebufferRenderbuffer(GL.GL_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0, GL.GL_RENDERBUFFER,
                                     self._resolve_color)
        self._check_fbo("resolve")
        self._fbo_size = (w, h)

    def _ensure_shadow_map(self):
        if self._shadow is not None:
            return
        tex = GL.glGenTextures(1)
        GL.glBindTexture(GL.GL_TEXTURE_2D, tex)
        GL.glTexImage2D(GL.GL_TEXTURE_2D, 0, GL.GL_DEPTH_COMPONENT24, SHADOW_MAP_SIZE, SHADOW_MAP_SIZE, 0,
                        GL.GL_DEPTH_COMPONENT, GL.GL_FLOAT, None)
        for p, v in ((GL.GL_TEXTURE_MIN_FILTER, GL.GL_LINEAR), (GL.GL_TEXTURE_MAG_FILTER, GL.GL_LINEAR),
                     (GL.GL_TEXTURE_WRAP_S, GL.GL_CLAMP_TO_EDGE), (GL.GL_TEXTURE_WRAP_T, GL.GL_CLAMP_TO_EDGE),
                     (GL.GL_TEXTURE_COMPARE_MODE, GL.GL_COMPARE_REF_TO_TEXTURE),
                     (GL.GL_TEXTURE_COMPARE_FUNC, GL.GL_LEQUAL)):
            GL.glTexParameteri(GL.GL_TEXTURE_2D, p, v)
        fbo = GL.glGenFramebuffers(1)
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, fbo)
        GL.glFramebufferTexture2D(GL.GL_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT, GL.GL_TEXTURE_2D, tex, 0)
        GL.glDrawBuffer(GL.GL_NONE)
        GL.glReadBuffer(GL.GL_NONE)
        self._check_fbo("shadow")
        self._shadow = (fbo, tex)

    @staticmethod
    def _check_fbo(name):
        status = GL.glCheckFramebufferStatus(GL.GL_FRAMEBUFFER)
        if status != GL.GL_FRAMEBUFFER_COMPLETE:
            raise RuntimeError(f"{name} framebuffer incomplete (status 0x{int(status):x})")

    # drawing -----------------------------------------------------------------------------
    def _upload(self, positions, normals, colors):
        data = np.concatenate([positions, normals, colors], axis=1).astype(np.float32)
        GL.glBindVertexArray(self._vao)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, self._vbo)
        GL.glBufferData(GL.GL_ARRAY_BUFFER, data.nbytes, data, GL.GL_STREAM_DRAW)
        stride = 10 * 4
        for loc, size, off in ((0, 3, 0), (1, 3, 12), (2, 4, 24)):
            GL.glEnableVertexAttribArray(loc)
            GL.glVertexAttribPointer(loc, size, GL.GL_FLOAT, GL.GL_FALSE, stride, ctypes.c_void_p(off))
        return len(data)

    def render(self, scene, camera, style=RenderStyle()):
        """Render ``scene`` seen by ``camera``.

        Parameters
        ----------
        scene : RenderScene
        camera : Camera
        style : RenderStyle

        Returns
        -------
        image : (camera.height, camera.width, 3) uint8 RGB, row 0 at the top
        """
        ss = int(style.supersampling)
        w, h = camera.width * ss, camera.height * ss
        tri_p, tri_n, tri_c, line_p, line_c, n_floor, n_opaque = _assemble(scene)
        with self._lock:
            if self._ctx is None:
                raise RuntimeError("renderer is closed")
            self._make_current()
            self._ensure_framebuffers(w, h)
            view_proj = (camera.projection_matrix() @ camera.view_matrix()).astype(np.float32)
            key_dir = -np.asarray(style.light_direction, dtype=float)
            key_dir /= np.linalg.norm(key_dir)
            light_vp = self._light_matrix(tri_p[n_floor:n_opaque], key_dir).astype(np.float32)
            n_tri = 0
            if len(tri_p):
                n_tri = self._upload(tri_p, tri_n, tri_c)
            use_shadows = bool(style.shadows and n_opaque > n_floor)
            if use_shadows:
                self._shadow_pass(light_vp, n_floor, n_opaque)
            self._begin_colour_pass(w, h, style.background)
            loc = self._set_lighting(view_proj, light_vp, camera.eye, key_dir, use_shadows)
            if n_opaque:
                GL.glUniform1i(loc("unlit"), 0)
                GL.glBindVertexArray(self._vao)
                GL.glEnable(GL.GL_POLYGON_OFFSET_FILL)
                GL.glPolygonOffset(1.0, 1.0)   # lines on the floor win the depth test
                GL.glDrawArrays(GL.GL_TRIANGLES, 0, n_opaque)
                GL.glDisable(GL.GL_POLYGON_OFFSET_FILL)
            if len(line_p):
                n_line = self._upload(line_p, np.zeros_like(line_p), line_c)
                GL.glUniform1i(loc("unlit"), 1)
                GL.glDrawArrays(GL.GL_LINES, 0, n_line)
            if n_tri > n_opaque:
                self._translucent_pass(loc, tri_p, tri_n, tri_c, n_opaque, n_tri)
            raw = self._read_pixels(w, h)
        return _downsampled(np.frombuffer(raw, dtype=np.uint8).reshape(h, w, 3)[::-1], ss)

    def _shadow_pass(self, light_vp, n_floor, n_opaque):
        """Depth of the opaque casters (vertices n_floor..n_opaque) seen from the key light into the shadow map."""
        self._ensure_shadow_map()
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self._shadow[0])
        GL.glViewport(0, 0, SHADOW_MAP_SIZE, SHADOW_MAP_SIZE)
        GL.glClear(GL.GL_DEPTH_BUFFER_BIT)
        GL.glEnable(GL.GL_DEPTH_TEST)
        GL.glUseProgram(self._depth_program)
        GL.glUniformMatrix4fv(GL.glGetUniformLocation(self._depth_program, "light_view_proj"),
                              1, GL.GL_TRUE, light_vp)
        GL.glBindVertexArray(self._vao)
        GL.glDrawArrays(GL.GL_TRIANGLES, n_floor, n_opaque - n_floor)  # opaque casters only

    def _begin_colour_pass(self, w, h, background):
        """Bind and clear the multisampled framebuffer (w x h px) to ``background`` (RGB 0-255), blending on."""
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self._msaa_fbo)
        GL.glViewport(0, 0, w, h)
        bg = np.asarray(background, dtype=float) / 255.0
        GL.glClearColor(bg[0], bg[1], bg[2], 1.0)
        GL.glClear(GL.GL_COLOR_BUFFER_BIT | GL.GL_DEPTH_BUFFER_BIT)
        GL.glEnable(GL.GL_DEPTH_TEST)
        GL.glEnable(GL.GL_MULTISAMPLE)
        GL.glEnable(GL.GL_BLEND)
        GL.glBlendFunc(GL.GL_SRC_ALPHA, GL.GL_ONE_MINUS_SRC_ALPHA)

    def _set_lighting(self, view_proj, light_vp, eye, key_dir, use_shadows):
        """Use the lit program with the camera, the key and fill lights and the shadow map; returns its uniform lookup."""
        prog = self._program
        GL.glUseProgram(prog)
        loc = lambda name: GL.glGetUniformLocation(prog, name)  # noqa: E731
        GL.glUniformMatrix4fv(loc("view_proj"), 1, GL.GL_TRUE, view_proj)
        GL.glUniformMatrix4fv(loc("light_view_proj"), 1, GL.GL_TRUE, light_vp)
        GL.glUniform3f(loc("eye"), *np.asarray(eye, dtype=float))
        GL.glUniform3f(loc("key_dir"), *key_dir)
        fill = np.array([-key_dir[0], -key_dir[1], 0.6])
        GL.glUniform3f(loc("fill_dir"), *(fill / np.linalg.norm(fill)))
        GL.glUniform1i(loc("use_shadows"), int(use_shadows))
        GL.glUniform1i(loc("shadow_map"), 0)
        if use_shadows:
            GL.glActiveTexture(GL.GL_TEXTURE0)
            GL.glBindTexture(GL.GL_TEXTURE_2D, self._shadow[1])
        return loc

    def _translucent_pass(self, loc, tri_p, tri_n, tri_c, n_opaque, n_tri):
        """The translucent triangles n_opaque..n_tri, drawn last: tested against but not written to the depth
        buffer, front faces only (the primitives are closed and wound counter-clockwise outward), so one layer blends."""
        self._upload(tri_p, tri_n, tri_c)
        GL.glUniform1i(loc("unlit"), 0)
        GL.glDepthMask(GL.GL_FALSE)
        GL.glEnable(GL.GL_CULL_FACE)
        GL.glCullFace(GL.GL_BACK)
        GL.glDrawArrays(GL.GL_TRIANGLES, n_opaque, n_tri - n_opaque)
        GL.glDisable(GL.GL_CULL_FACE)
        GL.glDepthMask(GL.GL_TRUE)

    def _read_pixels(self, w, h):
        """Resolve the multisampled image and read it back: w x h RGB bytes, bottom row first."""
        GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, self._msaa_fbo)
        GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, self._resolve_fbo)
        GL.glBlitFramebuffer(0, 0, w, h, 0, 0, w, h, GL.GL_COLOR_BUFFER_BIT, GL.GL_NEAREST)
        GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, self._resolve_fbo)
        GL.glPixelStorei(GL.GL_PACK_ALIGNMENT, 1)
        raw = GL.glReadPixels(0, 0, w, h, GL.GL_RGB, GL.GL_UNSIGNED_BYTE)
        GL.glFinish()
        return raw

    @staticmethod
    def _light_matrix(positions, key_dir):
        """Orthographic light view-projection fitted around the scene's triangles."""
        if len(positions) == 0:
            return np.eye(4)
        lo, hi = positions.min(axis=0), positions.max(axis=0)
        centre = 0.5 * (lo + hi)
        radius = max(0.5 * np.linalg.norm(hi - lo), 1e-3)
        up = np.array([0.0, 0.0, 1.0]) if abs(key_dir[2]) < 0.99 else np.array([1.0, 0.0, 0.0])
        view = look_at(centre + key_dir * 2.0 * radius, centre, up)
        return _ortho(radius, radius, 0.5 * radius, 3.5 * radius) @ view


def _downsampled(img, ss):
    """(H ss, W ss, 3) uint8 image averaged over ss x ss blocks (rounded) into (H, W, 3), contiguous."""
    if ss > 1:
        h, w = img.shape[0] // ss, img.shape[1] // ss
        img = img.reshape(h, ss, w, ss, 3).astype(np.uint32).sum(axis=(1, 3))
        img = ((img + (ss * ss) // 2) // (ss * ss)).astype(np.uint8)
    return np.ascontiguousarray(img)


def _assemble(scene):
    """Triangle soup (positions, normals, RGBA), line list (positions, RGBA) of a scene, the number
    of leading floor vertices (which receive but do not cast shadows) and the index where the
    translucent triangles (alpha < OPAQUE_ALPHA) start."""
    tp, tn, tc = [], [], []

    def add(p, n, color):
        color = np.asarray(color, dtype=float)
        tp.append(p)
        tn.append(n)
        tc.append(np.broadcast_to(color, (len(p), 4)) if color.ndim == 1 else color)

    lp, lc = [], []
    n_floor = 0
    if scene.grid is not None:
        quad, lp, lc = _floor_grid(scene.grid, scene.shapes)
        add(quad, np.tile([0.0, 0.0, 1.0], (6, 1)), scene.grid.plane_color)
        n_floor = 6
    for s in scene.shapes:
        p, n = s.mesh.triangles(s.pose)
        add(p, n, s.color)
    for strip in scene.line_strips:
        p, n = tube_triangles(strip.points, strip.width)
        if len(p):
            add(p, n, strip.color)
    for sl in scene.sphere_lists:
        if len(np.asarray(sl.points, dtype=float).reshape(-1, 3)):
            add(*_sphere_triangles(sl))
    cat = lambda xs, k: np.concatenate(xs) if xs else np.zeros((0, k))  # noqa: E731
    p, n, c = cat(tp, 3), cat(tn, 3), cat(tc, 4)
    # after the floor: opaque triangles, then translucent ones (drawn last without depth writes)
    translucent = np.repeat(c[n_floor::3, 3] < OPAQUE_ALPHA, 3)
    order = np.concatenate([np.arange(n_floor), n_floor + np.flatnonzero(~translucent),
                            n_floor + np.flatnonzero(translucent)])
    n_opaque = len(p) - int(translucent.sum())
    return p[order], n[order], c[order], cat(lp, 3), cat(lc, 4), n_floor, n_opaque


def _floor_grid(grid, shapes):
    """The floor of a GroundGrid: its quad (6, 3) m (two triangles) and its lines, lists of (4, 3) positions
    (two segments) and (4, 4) RGBA.  Without a given height the floor sits FLOOR_CLEARANCE (m) below the
    lowest shape vertex, and never above z = 0."""
    half = 0.5 * grid.size
    cx, cy = grid.center
    z = grid.height
    if z is None:
        lowest = min((float(np.min(sh.mesh.triangles(sh.pose)[0][:, 2])) for sh in shapes), default=0.0)
        z = min(0.0, lowest - FLOOR_CLEARANCE)
    quad = np.array([[cx - half, cy - half, z], [cx + half, cy - half, z], [cx + half, cy + half, z],
                     [cx - half, cy - half, z], [cx + half, cy + half, z], [cx - half, cy + half, z]])
    lp, lc = [], []
    count = int(round(grid.size / grid.spacing))
    offsets = -half + grid.spacing * np.arange(count + 1)
    for k, off in enumerate(offsets):
        color = grid.major_line_color if (k - count // 2) % grid.major_every == 0 else grid.line_color
        lp.append(np.array([[cx + off, cy - half, z], [cx + off, cy + half, z],
                            [cx - half, cy + off, z], [cx + half, cy + off, z]]))
        lc.append(np.tile(color, (4, 1)))
    return quad, lp, lc


def _sphere_triangles(sphere_list):
    """Triangle soup (positions m, normals, RGBA) of a non-empty SphereList: one sphere mesh per point.

    Raises InvalidInput when per-point colours are given with a shape other than (points, 4).
    """
    pts = np.asarray(sphere_list.points, dtype=float).reshape(-1, 3)
    ball = sphere_mesh(0.5 * sphere_list.diameter, stacks=MARKER_SPHERE_STACKS)
    bp, bn = ball.triangles()
    p = (pts[:, None, :] + bp[None]).reshape(-1, 3)
    n = np.broadcast_to(bn, (len(pts),) + bn.shape).reshape(-1, 3)
    color = np.asarray(sphere_list.color, dtype=float)
    if color.ndim == 2:
        if color.shape != (len(pts), 4):
            raise InvalidInput(f"sphere list colors shape {color.shape}, expected ({len(pts)}, 4)")
        color = np.repeat(color, len(bp), axis=0)
    return p, n, color


# --- files ------------------------------------------------------------------------------------
def write_png(image, path):
    """Write an (H, W, 3) uint8 RGB array to ``path`` as PNG (directories are created)."""
    from PIL import Image

    image = np.asarray(image)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise InvalidInput(f"image must be (H, W, 3) uint8, got {image.shape} {image.dtype}")
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    Image.fromarray(image).save(path, compress_level=3)  # zlib level 3: ~5x faster than optimize, ~10 % larger
    return path
