"""Offscreen toon renderer: the GLSL in ``shaders/`` run unchanged through moderngl on an EGL context.

Mesa's llvmpipe gives the context on machines without a GPU. One :class:`Renderer` (``get_renderer()``) holds
the context and the compiled programs; :meth:`Renderer.upload` turns :class:`DrawItem` arrays into a
:class:`GpuScene` once, and :meth:`Renderer.render` draws it for any camera and :class:`RenderOptions`, so a
turntable or a before/after pair reuses everything.

Shader assembly, the one rule: stage files are ``*.vert``, ``*.geom``, ``*.frag``; ``*.glsl`` files are includes.
A line ``#include "name.glsl"`` in a stage is replaced by that file's text (moderngl's ``Context.includes``, a
plain text substitution before compiling). The one other edit: the toon surface and the hull are compiled once per
set of fixed switches, each a ``#define NAME VALUE`` line after ``#version`` for a uniform the stage declares inside
``#ifndef NAME`` (the switches of the frame and of the item: style, specular, rim, base texture, ramp, alpha mask,
flat normals, outline encoding and width space). llvmpipe runs both sides of every branch, even a uniform one, so
an unused style or texture look-up cost as much as a used one; fixed, the compiler drops it (half the CPU of an
interactive frame). The pictures are the same: the code that runs is the code the uniform would have picked.

Passes, in order (each optional but the first): toon surface (colour and depth, plus the view normal when edges
are asked for), screen-space edges from depth and normal, inverted hull (front faces culled), geometry-shader
silhouettes, normal lines.
Colour math, blending and the MSAA resolve are linear in a float32 target; a last pass (srgb_encode.frag)
rounds it to 8-bit sRGB. (llvmpipe rounds float16 stores toward zero, which would split flat toon shades.)

Colour conventions: option colours (background, outline, specular, rim, normal lines) are sRGB display values
in [0, 1] like a colour picker's; ``DrawItem.base_color_factor`` and vertex colours are linear (glTF); textures
(base colour, ramp) are sRGB 8-bit images.
"""

from __future__ import annotations

import gc
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from toonprep.errors import ToonprepError, require
from toonprep.preview.camera import Camera, bounding_sphere

if TYPE_CHECKING:
    import moderngl


def _shader_dir() -> Path:
    """shaders/ of the source tree, or the copy a wheel installs as the package toonprep.shaders."""
    here = Path(__file__).resolve()
    for candidate in (here.parents[2] / "shaders", here.parents[1] / "shaders"):
        if (candidate / "toon.frag").is_file():
            return candidate
    raise ToonprepError(f"the toonprep shaders are missing (looked in {here.parents[2]} and {here.parents[1]})")


#: ``DrawItem.outline_encoding`` -> ``OUTLINE_*`` in shaders/outline_normal.glsl.
OUTLINE_ENCODINGS = {"vector": 0, "color": 1, "octahedral": 2}
_OUTLINE_LIGHTING_NORMAL = 3
OUTLINE_MODES = ("hull", "geometry", "screen")
EDGE_OPERATORS = {"sobel": 0, "roberts": 1}

_PROGRAMS = {
    "toon": ("toon.vert", None, "toon.frag"),
    "hull": ("outline_hull.vert", None, "solid_color.frag"),
    "silhouette": ("silhouette.vert", "silhouette.geom", "solid_color.frag"),
    "edges": ("fullscreen.vert", None, "edges_post.frag"),
    "encode": ("fullscreen.vert", None, "srgb_encode.frag"),
    "normals": ("debug_normals.vert", "debug_normals.geom", "solid_color.frag"),
}
_SPECIALISED = ("toon", "hull")  # compiled per set of fixed switches (Renderer._program), not once
# Values of attributes a primitive lacks (bound as one-element per-instance buffers).
_ATTRIBUTE_DEFAULTS = {
    "in_normal": (0.0, 0.0, 1.0),
    "in_uv": (0.0, 0.0),
    "in_color": (1.0, 1.0, 1.0, 1.0),
    "in_tangent": (1.0, 0.0, 0.0, 1.0),
    "in_outline": (0.0, 0.0, 0.0, 0.0),
    "in_mask": (0.5, 1.0),
}
_SRGB8_ALPHA8 = 0x8C43  # GL internal format: sampling decodes sRGB to linear
_FRAMEBUFFER_SRGB = 0x8DB9  # GL capability: writes to an sRGB target are encoded (render(direct=True))


@dataclass(frozen=True, eq=False)
class Ramp:
    """A ramp texture and how the toon shader reads it (what ``extras.toonprep.ramp`` of a material records).

    image         (w,3|4) one row, or (h,w,3|4): uint8 sRGB, or float32 linear in [0,1] (from 16-bit linear PNGs);
                  first row on top (glTF UV convention); sampled with nearest filtering, clamped
    half_lambert  u = 0.5*N.L + 0.5 (else u = max(N.L, 0))
    scale         the lookup is multiplied by it (2 for a TF2-style lightwarp, whose 50% grey is neutral)
    v             the row to read, glTF v (0 = top)
    """

    image: np.ndarray
    half_lambert: bool = True
    scale: float = 1.0
    v: float = 0.5


@dataclass(frozen=True, eq=False)
class DrawItem:
    """One primitive to draw: plain arrays in object space and a ``model`` matrix to world space.

    positions   (n,3) float, object space
    triangles   (m,3) integer indices into positions (counter-clockwise = front, glTF)
    normals     (n,3) lighting normals, or None for flat shading (face normals, as glTF requires)
    uvs         (n,2) TEXCOORD of the base-colour texture (glTF: origin top-left, v down) or None
    colors      (n,3|4) COLOR_0, linear, multiplies the base colour; its alpha is the outline width mask
    tangents    (n,4) TANGENT (xyz, w = bitangent sign), needed by the tangent-space outline encodings
    outline     (n,k) raw values of the channel holding the outline normal (k = 2..4; normalized integers
                already decoded to [0,1]), or None to push the hull along ``normals``
    outline_encoding  how ``outline`` decodes (shaders/outline_normal.glsl): "vector" (_OUTLINE_NORMAL or
                TANGENT.xyz, as stored, length kept), "color" (COLOR_n: rgb*2-1, alpha = width mask),
                "octahedral" (TEXCOORD_n, octahedral unit vector)
    outline_tangent_space   the decoded vector is in the TANGENT frame (needs normals and tangents)
    outline_unorm     octahedral values are unorm in [0,1] (mapped x*2-1), not float in [-1,1]
    adjacency   (m,6) triangles-with-adjacency indices (build-adjacency) for geometry silhouettes, or None
    model       (4,4) object -> world, column vectors; a mirroring matrix flips the front-face winding
    base_color_factor   linear RGBA; base_color_texture (h,w,3|4) uint8 sRGB image or None
    alpha_cutoff        glTF alphaMode MASK cut-off, or None for opaque (BLEND is drawn opaque)
    double_sided        draw back faces too, lit with the flipped normal
    ramp                the material's :class:`Ramp` (used unless ``RenderOptions.ramp`` overrides it), or None
    masks       (n,2) bake-masks (shadow-threshold offset: N.L + 2o - 1 in toon.frag, outline width scale in
                outline_hull.vert), or None for (0.5, 1)
    """

    positions: np.ndarray
    triangles: np.ndarray
    normals: np.ndarray | None = None
    uvs: np.ndarray | None = None
    colors: np.ndarray | None = None
    tangents: np.ndarray | None = None
    outline: np.ndarray | None = None
    outline_encoding: str = "vector"
    outline_tangent_space: bool = False
    outline_unorm: bool = False
    adjacency: np.ndarray | None = None
    model: np.ndarray = field(default_factory=lambda: np.eye(4))
    base_color_factor: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    base_color_texture: np.ndarray | None = None
    alpha_cutoff: float | None = None
    double_sided: bool = False
    ramp: Ramp | None = None
    masks: np.ndarray | None = None


@dataclass
class RenderOptions:
    """What to draw and how. Colours are sRGB display values in [0, 1] (module docstring); sizes in pixels.

    size            (width, height) of the image
    background      RGBA; alpha 0 gives a transparent PNG
    light_direction world space, from the surface toward the light (normalised here)
    bands           B of the quantized Lambert ceil(I*B)/B; 0 = smooth Lambert
    ambient         floor of the banded diffuse (0.12 as in the reference shader)
    ramp            a :class:`Ramp` for every item, replacing bands and the items' own ramps; None: each item's
                    ramp, else bands
    specular, specular_threshold, specular_power, specular_color     S = step(t, pow(max(N.H, 0), p))
    rim, rim_range, rim_color       R = smoothstep(r0, r1, 1 - max(N.V, 0)), added as R * rim_color
    outlines        any of "hull", "geometry", "screen" (empty: none)
    outline_color   RGBA of every outline
    outline_width   hull width: pixels when outline_width_space == "screen", else world units
    outline_distance_scaling    (d_ref, k_min, k_max): hull width times clamp(distance / d_ref, k_min, k_max)
    silhouette_width    width of geometry-shader silhouettes, pixels
    edge_operator, edge_depth_threshold, edge_normal_threshold   screen-space edges (shaders/edges_post.frag)
    samples         MSAA samples (0 = no antialiasing: exact colours, for tests); None: chosen from the scene's
                    triangle count and the image size (:func:`auto_samples`)
    normals         "none", "normal" (lighting normals) or "outline" (decoded outline normals) drawn as lines
    normals_length  line length in world units (None: 5% of the scene's bounding radius)
    """

    size: tuple[int, int] = (768, 768)
    background: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    light_direction: tuple[float, float, float] = (0.4, 0.75, 0.55)
    light_color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    bands: int = 3
    ambient: float = 0.12
    ramp: Ramp | None = None
    specular: bool = False
    specular_threshold: float = 0.5
    specular_power: float = 48.0
    specular_color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    rim: bool = False
    rim_range: tuple[float, float] = (0.55, 1.0)
    rim_color: tuple[float, float, float] = (0.45, 0.45, 0.45)
    outlines: tuple[str, ...] = ("hull",)
    outline_color: tuple[float, float, float, float] = (0.07, 0.05, 0.09, 1.0)
    outline_width: float = 2.0
    outline_width_space: str = "screen"
    outline_distance_scaling: tuple[float, float, float] | None = None
    silhouette_width: float = 2.0
    edge_operator: str = "sobel"
    edge_depth_threshold: float = 0.05
    edge_normal_threshold: float = 0.5
    samples: int | None = 4
    normals: str = "none"
    normals_length: float | None = None
    normals_color: tuple[float, float, float, float] = (0.1, 0.55, 1.0, 1.0)
    # Styles past the bands (shaders/hatching.glsl, shaders/dither.glsl); the shade they read is the diffuse
    # term above (bands or ramp). style: "toon", "hatching" or "dither".
    style: str = "toon"
    hatching: Any = None            # a toonprep.ramp.hatching.Tam; None: the default TAM (HatchSpec())
    hatch_tile_pixels: float = 256.0    # screen-space hatching: pixels one TAM tile spans (TAM size: 1:1)
    hatch_uv_scale: float | None = None  # tiles per TEXCOORD unit instead of screen space
    dither: str = "bayer"           # "bayer" (8x8, in the shader) or "blue-noise" (toonprep.ramp.dither)
    ink_color: tuple[float, float, float] = (0.07, 0.05, 0.09)
    paper_color: tuple[float, float, float] = (1.0, 1.0, 1.0)


@dataclass(eq=False)
class _GpuItem:
    streams: dict[str, tuple[moderngl.Buffer, str]]  # vertex attribute name -> (buffer, moderngl format)
    index_buffer: moderngl.Buffer
    normals: moderngl.VertexArray
    silhouette: moderngl.VertexArray | None
    texture: moderngl.Texture | None
    ramp: tuple[Ramp, moderngl.Texture] | None
    model: np.ndarray
    normal_matrix: np.ndarray
    winding: float
    outline_encoding: int
    outline_tangent_space: bool
    outline_unorm: bool
    base_color_factor: tuple[float, float, float, float]
    alpha_cutoff: float
    double_sided: bool
    flat: bool
    #: the vertex buffers by attribute name ("in_normal", "in_color", ...): a viewer rewrites them in place
    buffers: dict[str, moderngl.Buffer] = field(default_factory=dict)
    #: VAOs of the specialised toon / hull programs drawing this item, by (program name, fixed switches)
    vertex_arrays: dict[tuple, moderngl.VertexArray] = field(default_factory=dict)


@dataclass(eq=False)
class GpuScene:
    """Draw items uploaded to the GPU, and the world-space bounding sphere of what will be drawn."""

    items: list[_GpuItem]
    center: np.ndarray
    radius: float
    triangles: int = 0  # surface triangles drawn (what auto_samples weighs)
    _resources: list = field(default_factory=list)
    _ctx: Any = None

    def release(self) -> None:
        """Free the GPU buffers and textures (the scene cannot be drawn afterwards)."""
        if self._resources:
            with self._ctx:
                for resource in self._resources:
                    resource.release()
        self._resources.clear()
        self.items.clear()


@dataclass(eq=False)
class _Targets:
    """Render targets for one (size, samples): scene colour/normal/depth, resolved colour, edge inputs."""

    size: tuple[int, int]
    samples: int
    scene: moderngl.Framebuffer          # colour + view normal + depth (toon pass)
    color: moderngl.Framebuffer          # colour + depth (hull, silhouettes, lines)
    color_only: moderngl.Framebuffer     # colour, no depth (edge compositing, resolve source)
    normal: moderngl.Framebuffer         # view normal + depth (clear, copy source for the edges)
    edge_inputs: moderngl.Framebuffer    # single-sample normal + depth textures read by edges_post.frag
    resolved: moderngl.Framebuffer       # single-sample linear colour texture read by srgb_encode.frag
    output: moderngl.Framebuffer         # RGBA8UI sRGB result, read back
    normal_texture: moderngl.Texture
    depth_texture: moderngl.Texture
    resolved_texture: moderngl.Texture
    resources: list


def _import_moderngl():
    try:
        import moderngl
    except ImportError as err:
        raise ToonprepError("the previewer needs moderngl: pip install 'toonprep[preview]'") from err
    return moderngl


def _srgb_to_linear(color: Sequence[float]) -> tuple[float, ...]:
    """sRGB display colour (3 or 4 values in [0,1]) -> linear; alpha passes unchanged."""
    c = np.clip(np.asarray(color, dtype=np.float64), 0.0, 1.0)
    rgb = np.where(c[:3] <= 0.04045, c[:3] / 12.92, ((c[:3] + 0.055) / 1.055) ** 2.4)
    return tuple(float(v) for v in np.concatenate([rgb, c[3:]]))


def _set(program: moderngl.Program, name: str, value) -> None:
    """Set a uniform if the program uses it; (k,k) arrays are written column-major as GLSL expects."""
    member = program.get(name, None)
    if member is None:
        return
    if isinstance(value, np.ndarray):
        member.write(np.ascontiguousarray(value.T, dtype=np.float32).tobytes())
    else:
        member.value = value


def _array(name: str, index: int, value, columns: Sequence[int], rows: int | None, dtype) -> np.ndarray:
    """``value`` as a C-contiguous (rows, c) array of ``dtype`` with c in ``columns``, or a one-line error."""
    array = np.asarray(value)
    ok = array.ndim == 2 and array.shape[1] in columns and (rows is None or array.shape[0] == rows)
    wanted = "|".join(str(c) for c in columns)
    require(ok, f"draw item {index}: {name} must have shape ({rows if rows is not None else 'm'}, {wanted}), "
                f"got {array.shape}")
    array = np.ascontiguousarray(array, dtype=dtype)
    if dtype == np.float32:
        require(bool(np.isfinite(array).all()), f"draw item {index}: {name} holds NaN or infinite values")
    return array


def _indices(name: str, index: int, value, width: int, vertex_count: int) -> np.ndarray:
    """``value`` as C-contiguous (m, width) uint32 indices, each < ``vertex_count``, or a one-line error."""
    array = np.asarray(value)
    require(array.ndim == 2 and array.shape[1] == width and np.issubdtype(array.dtype, np.integer),
            f"draw item {index}: {name} must be integers of shape (m, {width}), got {array.dtype} {array.shape}")
    in_range = array.size == 0 or (
        (np.issubdtype(array.dtype, np.unsignedinteger) or int(array.min()) >= 0) and int(array.max()) < vertex_count
    )
    require(in_range, f"draw item {index}: {name} index out of range (vertex count {vertex_count})")
    return np.ascontiguousarray(array, dtype=np.uint32)


def _rgba8(image, what: str) -> np.ndarray:
    """(h,w,3|4) uint8 image -> C-contiguous (h,w,4) uint8 (opaque when it has no alpha)."""
    image = np.asarray(image)
    require(image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] in (3, 4) and image.size > 0,
            f"{what} must be an 8-bit (h, w, 3|4) image, got {image.dtype} {image.shape}")
    if image.shape[2] == 3:
        image = np.concatenate([image, np.full(image.shape[:2] + (1,), 255, np.uint8)], axis=2)
    return np.ascontiguousarray(image)


class Renderer:
    """An EGL OpenGL 3.3 context with the toonprep programs compiled; draws :class:`GpuScene` offscreen."""

    def __init__(self, fix_switches: bool = True) -> None:
        """Create the context and compile shaders/; :class:`ToonprepError` if no context can be made.

        ``fix_switches`` False keeps every switch of toon.frag / outline_hull.vert a uniform, as an engine would
        (the same pictures, slower on a CPU rasteriser: the tests compare the two)."""
        self._mgl = moderngl = _import_moderngl()
        try:
            self.ctx = moderngl.create_context(standalone=True, backend="egl", require=330)
        except Exception as err:  # moderngl/glcontext raise plain Exceptions with the EGL reason
            raise ToonprepError(
                f"no OpenGL 3.3 context could be made through EGL ({str(err).strip() or type(err).__name__}); "
                "install Mesa's EGL and llvmpipe (Debian: libegl1 libgl1-mesa-dri) or a GPU driver"
            ) from err
        self._shader_dir = _shader_dir()
        for include in sorted(self._shader_dir.glob("*.glsl")):
            self.ctx.includes[include.name] = include.read_text()
        self._programs = {name: self._compile(*stages) for name, stages in _PROGRAMS.items()
                          if name not in _SPECIALISED}
        self._specialised: dict[tuple, moderngl.Program] = {}  # (program name, fixed switches) -> program
        self._fix_switches = fix_switches
        self._defaults = {
            name: self.ctx.buffer(np.asarray(value, dtype=np.float32).tobytes())
            for name, value in _ATTRIBUTE_DEFAULTS.items()
        }
        self._fullscreen = {name: self.ctx.vertex_array(self._programs[name], []) for name in ("edges", "encode")}
        self._targets: _Targets | None = None
        self._ramp: tuple[Ramp, moderngl.Texture] | None = None
        self._style_textures: dict[str, tuple[Any, moderngl.Texture]] = {}
        self._direct: tuple | None = None  # (size, framebuffer, colour texture, depth) of render(direct=True)

    def alive(self) -> bool:
        """Whether the context still works (can make a buffer)."""
        try:
            with self.ctx:
                self.ctx.buffer(reserve=4).release()
        except Exception:  # moderngl.Error, or glcontext's plain Exception
            return False
        return True

    @property
    def renderer_name(self) -> str:
        """GL_RENDERER of the context (e.g. "llvmpipe (LLVM 15.0.6, 256 bits)")."""
        return self.ctx.info["GL_RENDERER"]

    def _compile(self, vertex: str, geometry: str | None, fragment: str, fixed: tuple = ()) -> moderngl.Program:
        """Link the stages; ``fixed`` ((name, GLSL value) pairs) become ``#define`` lines after each ``#version``."""
        defines = "".join(f"#define {name} {value}\n" for name, value in fixed)
        sources = {}
        for name in (vertex, geometry, fragment):
            if name:
                version, _, rest = (self._shader_dir / name).read_text().partition("\n")
                sources[name] = f"{version}\n{defines}{rest}"
        try:
            return self.ctx.program(
                vertex_shader=sources[vertex],
                geometry_shader=sources[geometry] if geometry else None,
                fragment_shader=sources[fragment],
            )
        except Exception as err:
            raise ToonprepError(f"shaders {vertex}/{geometry or '-'}/{fragment} do not compile: {err}") from err

    # -- upload -------------------------------------------------------------------------------------------------

    def upload(self, items: Sequence[DrawItem]) -> GpuScene:
        """Check and copy ``items`` to the GPU. Items without triangles or with a singular model are skipped.

        Raises :class:`ToonprepError` (naming the item) for wrong shapes, NaN values, out-of-range indices or a
        tangent-space outline without tangents, and when nothing drawable remains.
        """
        gc.collect()  # let an unreachable VTK window finalize now, not in the middle of the upload
        if not self.alive():  # VTK terminated EGL (closing, or garbage-collecting, an offscreen window): start over
            self.__init__()
        try:
            with self.ctx:  # current again even if another library (VTK) made its own context current meanwhile
                return self._upload(items)
        except self._mgl.Error:  # the context died in a way alive() did not see: one fresh start, then give up
            self.__init__()
            with self.ctx:
                return self._upload(items)

    def _upload(self, items: Sequence[DrawItem]) -> GpuScene:
        scene = GpuScene(items=[], center=np.zeros(3), radius=0.0, _ctx=self.ctx)
        textures: dict[int, moderngl.Texture] = {}
        world_points = []
        for index, item in enumerate(items):
            model = np.asarray(item.model, dtype=np.float64)
            require(model.shape == (4, 4) and bool(np.isfinite(model).all()),
                    f"draw item {index}: model must be a finite (4, 4) matrix")
            determinant = float(np.linalg.det(model[:3, :3]))
            triangles = _indices("triangles", index, item.triangles, 3, len(np.asarray(item.positions)))
            if determinant == 0.0 or triangles.shape[0] == 0:
                continue
            gpu_item = self._upload_item(scene, index, item, model, determinant, triangles, textures)
            scene.items.append(gpu_item)
            scene.triangles += int(triangles.shape[0])
            positions = np.asarray(item.positions, dtype=np.float32)
            if np.array_equal(model, np.eye(4)):  # the same points, without a slow (n, 3) @ (3, 3) float32 product
                world_points.append(positions)
            else:
                world_points.append(positions @ model[:3, :3].T.astype(np.float32) + model[:3, 3].astype(np.float32))
        require(bool(scene.items), "nothing to draw: no primitive has triangles")
        scene.center, scene.radius = bounding_sphere(np.concatenate(world_points))
        return scene

    def _buffer(self, scene: GpuScene, array: np.ndarray) -> moderngl.Buffer:
        buffer = self.ctx.buffer(array.tobytes())
        scene._resources.append(buffer)
        return buffer

    def _program(self, scene: GpuScene, item: _GpuItem, name: str, switches: dict[str, Any]):
        """Program ``name`` ("toon" or "hull") for the uniform values ``switches`` (bool, int, float or a 3-tuple),
        and the VAO drawing ``item`` with it. The switches are compiled in (a program per set of values, made once,
        as a VAO per item and set), or, with ``fix_switches`` False, set as uniforms of the one program."""
        fixed = tuple(sorted(switches.items())) if self._fix_switches else ()
        key = (name, fixed)
        program = self._specialised.get(key)
        if program is None:
            defines = tuple((uniform, _glsl_literal(value)) for uniform, value in fixed)
            program = self._specialised[key] = self._compile(*_PROGRAMS[name], fixed=defines)
        vao = item.vertex_arrays.get(key)
        if vao is None:
            vao = item.vertex_arrays[key] = self._vertex_array(scene, program, item.streams, item.index_buffer)
        if not fixed:
            for uniform, value in switches.items():
                _set(program, uniform, value)
        return program, vao

    def _vertex_array(self, scene, program, streams, index_buffer=None) -> moderngl.VertexArray:
        """VAO binding the attributes ``program`` (a name of _PROGRAMS, or a program) uses: ``streams`` name ->
        (buffer, format); defaults else."""
        program = self._programs[program] if isinstance(program, str) else program
        content = []
        for name in ("in_position", *_ATTRIBUTE_DEFAULTS):
            if program.get(name, None) is None:
                continue
            if name in streams:
                content.append((streams[name][0], streams[name][1], name))
            else:
                size = len(_ATTRIBUTE_DEFAULTS[name])
                content.append((self._defaults[name], f"{size}f/i", name))
        vao = self.ctx.vertex_array(program, content, index_buffer, index_element_size=4)
        scene._resources.append(vao)
        return vao

    def _upload_item(self, scene, index, item, model, determinant, triangles, textures) -> _GpuItem:
        positions = _array("positions", index, item.positions, (3,), None, np.float32)
        n = positions.shape[0]
        streams = {"in_position": (self._buffer(scene, positions), "3f")}
        if item.normals is not None:
            streams["in_normal"] = (self._buffer(scene, _array("normals", index, item.normals, (3,), n,
                                                               np.float32)), "3f")
        if item.uvs is not None:
            streams["in_uv"] = (self._buffer(scene, _array("uvs", index, item.uvs, (2,), n, np.float32)), "2f")
        if item.colors is not None:
            colors = _array("colors", index, item.colors, (3, 4), n, np.float32)
            streams["in_color"] = (self._buffer(scene, colors), f"{colors.shape[1]}f")
        if item.masks is not None:
            streams["in_mask"] = (self._buffer(scene, _array("masks", index, item.masks, (2,), n, np.float32)), "2f")
        if item.tangents is not None:
            streams["in_tangent"] = (self._buffer(scene, _array("tangents", index, item.tangents, (4,), n,
                                                                np.float32)), "4f")
        if item.outline is not None:
            require(item.outline_encoding in OUTLINE_ENCODINGS,
                    f"draw item {index}: outline_encoding must be one of {', '.join(OUTLINE_ENCODINGS)}, "
                    f"got {item.outline_encoding!r}")
            outline = _array("outline", index, item.outline, (2, 3, 4), n, np.float32)
            streams["in_outline"] = (self._buffer(scene, outline), f"{outline.shape[1]}f")
            encoding = OUTLINE_ENCODINGS[item.outline_encoding]
            if item.outline_tangent_space:
                require(item.tangents is not None and item.normals is not None,
                        f"draw item {index}: a tangent-space outline normal needs NORMAL and TANGENT")
        else:
            encoding = _OUTLINE_LIGHTING_NORMAL
        index_buffer = self._buffer(scene, triangles)
        silhouette = None
        if item.adjacency is not None:
            adjacency = _indices("adjacency", index, item.adjacency, 6, n)
            silhouette = self._vertex_array(scene, "silhouette", streams, self._buffer(scene, adjacency))
        texture = ramp = None
        if item.base_color_texture is not None:
            key = id(item.base_color_texture)
            if key not in textures:
                textures[key] = self._texture(scene, _rgba8(item.base_color_texture, "base colour texture"))
            texture = textures[key]
        if item.ramp is not None:
            key = id(item.ramp.image)
            if key not in textures:
                textures[key] = self._ramp_texture(scene, item.ramp)
            ramp = item.ramp, textures[key]
        inverse_transpose = np.linalg.inv(model[:3, :3]).T
        factor = np.asarray(item.base_color_factor, dtype=np.float64)
        require(factor.shape == (4,) and bool(np.isfinite(factor).all()),
                f"draw item {index}: base_color_factor must be 4 finite numbers")
        return _GpuItem(
            streams=streams,
            index_buffer=index_buffer,
            normals=self._vertex_array(scene, "normals", streams),
            silhouette=silhouette,
            texture=texture,
            ramp=ramp,
            model=model,
            normal_matrix=inverse_transpose / np.abs(inverse_transpose).max(),
            winding=1.0 if determinant > 0.0 else -1.0,
            outline_encoding=encoding,
            outline_tangent_space=bool(item.outline_tangent_space) and item.outline is not None,
            outline_unorm=bool(item.outline_unorm),
            base_color_factor=tuple(float(v) for v in factor),
            alpha_cutoff=-1.0 if item.alpha_cutoff is None else float(item.alpha_cutoff),
            double_sided=bool(item.double_sided),
            flat=item.normals is None,
            buffers={name: buffer for name, (buffer, _) in streams.items()},
        )

    def _texture(self, scene: GpuScene, image: np.ndarray) -> moderngl.Texture:
        """Repeating, mipmapped sRGB texture of an (h,w,4) uint8 image whose first row is the top (glTF UVs)."""
        height, width = image.shape[:2]
        texture = self.ctx.texture((width, height), 4, image.tobytes(), internal_format=_SRGB8_ALPHA8)
        texture.build_mipmaps()
        texture.filter = (self._mgl.LINEAR_MIPMAP_LINEAR, self._mgl.LINEAR)
        scene._resources.append(texture)
        return texture

    def _ramp_texture(self, scene: GpuScene | None, ramp: Ramp) -> moderngl.Texture:
        """Ramp texture: nearest filter, clamped, no mipmaps; uint8 images as sRGB, float32 as linear."""
        image = np.asarray(ramp.image)
        if image.ndim == 2 and image.shape[1] in (3, 4):
            image = image[None]
        if image.dtype == np.uint8:
            image = _rgba8(image, "ramp")
            texture = self.ctx.texture(image.shape[1::-1], 4, image.tobytes(), internal_format=_SRGB8_ALPHA8)
        else:
            require(image.ndim == 3 and image.shape[2] in (3, 4) and image.dtype == np.float32
                    and bool(np.isfinite(image).all()),
                    f"a ramp must be uint8 sRGB or finite float32 linear (h, w, 3|4), got {image.dtype} {image.shape}")
            rgba = np.ones(image.shape[:2] + (4,), np.float32)
            rgba[..., : image.shape[2]] = image
            texture = self.ctx.texture(image.shape[1::-1], 4, rgba.tobytes(), dtype="f4")
        texture.repeat_x = texture.repeat_y = False
        texture.filter = (self._mgl.NEAREST, self._mgl.NEAREST)
        if scene is not None:
            scene._resources.append(texture)
        return texture

    # -- render -------------------------------------------------------------------------------------------------

    def render(self, scene: GpuScene, camera: Camera, options: RenderOptions | None = None, *,
               direct: bool = False) -> np.ndarray:
        """Draw ``scene`` seen by ``camera``: an (H, W, 4) uint8 sRGB image, top row first, alpha = coverage.

        ``direct`` (interactive frames): when the frame has no MSAA and no screen-space edges, the same programs
        draw straight into an 8-bit sRGB target that encodes on write (GL_FRAMEBUFFER_SRGB), without the float
        target, its copy and the srgb_encode.frag pass. Flat toon shades come out the same; the GL's encoding may
        round a value one step apart from srgb_encode.frag's, so pictures to keep use the default path.
        """
        with self.ctx:
            return self._render(scene, camera, options, direct)

    def _render(self, scene: GpuScene, camera: Camera, options: RenderOptions | None,
                direct: bool = False) -> np.ndarray:
        options = options or RenderOptions()
        width, height = _check_options(options, self.ctx.max_samples)
        mgl, ctx = self._mgl, self.ctx
        samples = self.samples_for(scene, options)
        if direct and samples == 0 and "screen" not in options.outlines:
            return self._render_direct(scene, camera, options, width, height)
        targets = self._targets_for((width, height), samples)
        view = camera.view_matrix()
        projection = camera.projection_matrix(width / height)
        view_projection = projection @ view
        eye = tuple(float(v) for v in camera.eye)
        ctx.viewport = (0, 0, width, height)

        edges = "screen" in options.outlines
        targets.color.clear(*_srgb_to_linear(options.background), depth=1.0)
        ctx.disable(mgl.BLEND)
        ctx.enable(mgl.DEPTH_TEST)
        ctx.depth_func = "<"

        if edges:  # the view-normal target costs a second colour write per sample: only when edges need it
            targets.normal.clear(0.0, 0.0, 0.0, 0.0)
            targets.scene.use()
        else:
            targets.color.use()
        self._draw_surfaces(scene, options, view, view_projection, eye)
        outline_color = _srgb_to_linear(options.outline_color)
        if edges:
            self._draw_edges(targets, options, camera, outline_color)
        targets.color.use()
        ctx.enable(mgl.DEPTH_TEST)
        self._draw_outlines(scene, options, view, projection, eye, width, height)
        ctx.copy_framebuffer(targets.resolved, targets.color_only)
        targets.output.use()
        ctx.disable(mgl.DEPTH_TEST)
        targets.resolved_texture.use(0)
        _set(self._programs["encode"], "u_linear", 0)
        self._fullscreen["encode"].render(mgl.TRIANGLES, vertices=3)
        pixels = np.frombuffer(targets.output.read(components=4, dtype="u1"), dtype=np.uint8)
        return np.ascontiguousarray(pixels.reshape(height, width, 4)[::-1])

    def _draw_outlines(self, scene, options, view, projection, eye, width, height) -> None:
        """The passes after the surface and the edges, into the bound target: hulls, silhouettes, normal lines."""
        mgl, ctx = self._mgl, self.ctx
        outline_color = _srgb_to_linear(options.outline_color)
        if "hull" in options.outlines:
            self._draw_hulls(scene, options, view, projection, eye, height, outline_color)
        ctx.disable(mgl.CULL_FACE)
        ctx.depth_func = "<="
        if "geometry" in options.outlines:
            program = self._programs["silhouette"]
            _set(program, "u_view", view)
            _set(program, "u_projection", projection)
            _set(program, "u_viewport_size", (float(width), float(height)))
            _set(program, "u_width", float(options.silhouette_width))
            _set(program, "u_depth_bias", 2e-4)
            _set(program, "u_color", outline_color)
            for item in scene.items:
                if item.silhouette is not None:
                    _set(program, "u_model", item.model)
                    _set(program, "u_winding", item.winding)
                    item.silhouette.render(mgl.TRIANGLES_ADJACENCY)
        if options.normals != "none":
            self._draw_normal_lines(scene, options, projection @ view)

    def _render_direct(self, scene: GpuScene, camera: Camera, options: RenderOptions, width: int,
                       height: int) -> np.ndarray:
        """:meth:`render` with ``direct``: the passes of :meth:`_render` but the edges, into a GL-encoded sRGB8
        target (made once per size), read back as is."""
        mgl, ctx = self._mgl, self.ctx
        if self._direct is None or self._direct[0] != (width, height):
            if self._direct is not None:
                for resource in self._direct[1:]:
                    resource.release()
            color = ctx.texture((width, height), 4, internal_format=_SRGB8_ALPHA8)
            depth = ctx.depth_renderbuffer((width, height))
            self._direct = ((width, height), ctx.framebuffer([color], depth), color, depth)
        framebuffer = self._direct[1]
        view = camera.view_matrix()
        projection = camera.projection_matrix(width / height)
        eye = tuple(float(v) for v in camera.eye)
        ctx.enable_direct(_FRAMEBUFFER_SRGB)
        try:
            framebuffer.use()
            ctx.viewport = (0, 0, width, height)
            framebuffer.clear(*_srgb_to_linear(options.background), depth=1.0)
            ctx.disable(mgl.BLEND)
            ctx.enable(mgl.DEPTH_TEST)
            ctx.depth_func = "<"
            self._draw_surfaces(scene, options, view, projection @ view, eye)
            _gl_call("glFlush")  # llvmpipe's threads rasterise the surfaces while this one sets up the outlines
            self._draw_outlines(scene, options, view, projection, eye, width, height)
            _gl_call("glFinish")  # the wait for the rasterisers without the GIL: other threads run meanwhile
            pixels = np.frombuffer(self._direct[2].read(), dtype=np.uint8)  # (framebuffer.read lags a frame here)
        finally:
            ctx.disable_direct(_FRAMEBUFFER_SRGB)
        return pixels.reshape(height, width, 4)[::-1]

    def samples_for(self, scene: GpuScene, options: RenderOptions) -> int:
        """The MSAA sample count :meth:`render` uses: ``options.samples``, or :func:`auto_samples` when None."""
        if options.samples is not None:
            return int(options.samples)
        width, height = (int(v) for v in options.size)
        return auto_samples(scene.triangles, width * height, self.ctx.max_samples)

    def _draw_surfaces(self, scene, options, view, view_projection, eye) -> None:
        from toonprep.preview import styles

        mgl = self._mgl
        require(options.style in styles.STYLES, f"style must be one of {', '.join(styles.STYLES)}")
        require(options.dither in styles.DITHERS, f"dither must be one of {', '.join(styles.DITHERS)}")
        frame = {"u_style": styles.STYLES.index(options.style), "u_specular": bool(options.specular),
                 "u_rim": bool(options.rim)}
        light = np.asarray(options.light_direction, dtype=np.float64)
        shared_ramp = (options.ramp, self._options_ramp(options.ramp)) if options.ramp is not None else None
        prepared: set[int] = set()
        for item in scene.items:
            ramp = shared_ramp or item.ramp
            switches = {**frame, "u_has_base_color_texture": item.texture is not None, "u_use_ramp": ramp is not None,
                        "u_flat_normals": item.flat}
            if item.alpha_cutoff < 0.0:
                switches["u_alpha_cutoff"] = -1.0
            program, vertex_array = self._program(scene, item, "toon", switches)
            if id(program) not in prepared:  # the frame's uniforms, once per program drawn
                prepared.add(id(program))
                _set(program, "u_view_projection", view_projection)
                _set(program, "u_view_rotation", view[:3, :3])
                _set(program, "u_light_direction", tuple(light / np.linalg.norm(light)))
                _set(program, "u_light_color", tuple(float(v) for v in options.light_color))
                _set(program, "u_camera_position", eye)
                _set(program, "u_bands", int(options.bands))
                _set(program, "u_ambient", float(options.ambient))
                _set(program, "u_specular_threshold", float(options.specular_threshold))
                _set(program, "u_specular_power", float(options.specular_power))
                _set(program, "u_specular_color", _srgb_to_linear(options.specular_color))
                _set(program, "u_rim_range", tuple(float(v) for v in options.rim_range))
                _set(program, "u_rim_color", _srgb_to_linear(options.rim_color))
                _set(program, "u_base_color_texture", 0)
                _set(program, "u_ramp", 1)
                self._set_style(program, options)
            if item.double_sided:
                self.ctx.disable(mgl.CULL_FACE)
            else:
                self.ctx.enable(mgl.CULL_FACE)
                self.ctx.cull_face = "back"
            self.ctx.front_face = "ccw" if item.winding > 0 else "cw"
            _set(program, "u_model", item.model)
            _set(program, "u_normal_matrix", item.normal_matrix)
            _set(program, "u_base_color_factor", item.base_color_factor)
            _set(program, "u_alpha_cutoff", item.alpha_cutoff)  # (a fixed -1.0 where the item has no mask)
            if item.texture is not None:
                item.texture.use(0)
            if ramp is not None:
                _set(program, "u_ramp_half_lambert", bool(ramp[0].half_lambert))
                _set(program, "u_ramp_scale", float(ramp[0].scale))
                _set(program, "u_ramp_v", float(ramp[0].v))
                ramp[1].use(1)
            vertex_array.render()

    def _draw_edges(self, targets, options, camera, color) -> None:
        mgl, program = self._mgl, self._programs["edges"]
        self.ctx.copy_framebuffer(targets.edge_inputs, targets.normal)
        targets.color_only.use()
        self.ctx.disable(mgl.DEPTH_TEST)
        self.ctx.enable(mgl.BLEND)
        self.ctx.blend_func = mgl.SRC_ALPHA, mgl.ONE_MINUS_SRC_ALPHA
        targets.depth_texture.use(2)
        targets.normal_texture.use(3)
        _set(program, "u_depth", 2)
        _set(program, "u_view_normal", 3)
        _set(program, "u_operator", EDGE_OPERATORS[options.edge_operator])
        _set(program, "u_depth_range", (float(camera.near), float(camera.far)))
        _set(program, "u_depth_threshold", float(options.edge_depth_threshold))
        _set(program, "u_normal_threshold", float(options.edge_normal_threshold))
        _set(program, "u_edge_color", color)
        self._fullscreen["edges"].render(mgl.TRIANGLES, vertices=3)
        self.ctx.disable(mgl.BLEND)

    def _draw_hulls(self, scene, options, view, projection, eye, height, color) -> None:
        mgl = self._mgl
        scaling = options.outline_distance_scaling
        frame = {"u_outline_screen_space": options.outline_width_space == "screen"}
        if not scaling or float(scaling[0]) <= 0.0:
            frame["u_distance_scaling"] = (0.0, 1.0, 1.0)
        self.ctx.enable(mgl.CULL_FACE)
        self.ctx.cull_face = "front"
        prepared: set[int] = set()
        for item in scene.items:
            switches = {**frame, "u_outline_encoding": int(item.outline_encoding),
                        "u_outline_tangent_space": bool(item.outline_tangent_space),
                        "u_outline_unorm": bool(item.outline_unorm)}
            program, vertex_array = self._program(scene, item, "hull", switches)
            if id(program) not in prepared:  # the frame's uniforms, once per program drawn
                prepared.add(id(program))
                _set(program, "u_view", view)
                _set(program, "u_projection", projection)
                _set(program, "u_camera_position", eye)
                _set(program, "u_viewport_height", float(height))
                _set(program, "u_outline_width", float(options.outline_width))
                if scaling:
                    _set(program, "u_distance_scaling", tuple(float(v) for v in scaling))
                _set(program, "u_color", color)
            self.ctx.front_face = "ccw" if item.winding > 0 else "cw"
            _set(program, "u_model", item.model)
            _set(program, "u_normal_matrix", item.normal_matrix)
            vertex_array.render()

    def _draw_normal_lines(self, scene, options, view_projection) -> None:
        program = self._programs["normals"]
        length = options.normals_length if options.normals_length is not None else 0.05 * scene.radius
        _set(program, "u_view_projection", view_projection)
        _set(program, "u_length", float(length))
        _set(program, "u_color", _srgb_to_linear(options.normals_color))
        for item in scene.items:
            show_outline = options.normals == "outline"
            _set(program, "u_model", item.model)
            _set(program, "u_normal_matrix", item.normal_matrix)
            _set(program, "u_outline_encoding", item.outline_encoding if show_outline else _OUTLINE_LIGHTING_NORMAL)
            _set(program, "u_outline_tangent_space", item.outline_tangent_space)
            _set(program, "u_outline_unorm", item.outline_unorm)
            item.normals.render(self._mgl.POINTS)

    def _set_style(self, program, options: RenderOptions) -> None:
        """Uniforms and textures of hatching.glsl / dither.glsl (units 4 and 5, always bound: distinct types)."""
        from toonprep.preview import styles

        _set(program, "u_tam", 4)
        _set(program, "u_blue_noise", 5)
        _set(program, "u_ink_color", _srgb_to_linear(options.ink_color))
        _set(program, "u_paper_color", _srgb_to_linear(options.paper_color))
        tam = options.hatching if options.style == "hatching" else None
        if options.style == "hatching" and tam is None:
            tam = styles.default_tam()
        tam_texture = self._style_texture("tam", tam, styles.tam_texture)
        tam_texture.use(4)
        blue = self._style_texture("blue", styles.blue_noise_map() if options.dither == "blue-noise" else None,
                                   styles.threshold_texture)
        blue.use(5)
        _set(program, "u_dither_blue_noise", options.dither == "blue-noise")
        if tam is not None:
            tones = list(tam.spec.tones) + [1.0] * (16 - len(tam.spec.tones))
            _set(program, "u_tam_levels", len(tam.spec.tones))
            _set(program, "u_tam_tones", tuple(tones))
            _set(program, "u_tam_mips", len(tam.ink))
            _set(program, "u_tam_size", float(tam.spec.size))
        _set(program, "u_hatch_screen_space", options.hatch_uv_scale is None)
        _set(program, "u_hatch_tile_pixels", float(options.hatch_tile_pixels))
        _set(program, "u_hatch_uv_scale", float(options.hatch_uv_scale or 1.0))

    def _style_texture(self, key: str, source, make) -> moderngl.Texture:
        """The texture ``make(ctx, source)`` of a style input, made again only when another object comes."""
        held = self._style_textures.get(key)
        if held is None or held[0] is not source:
            if held is not None:
                held[1].release()
            held = self._style_textures[key] = (source, make(self.ctx, source))
        return held[1]

    def _options_ramp(self, ramp: Ramp) -> moderngl.Texture:
        """The texture of ``RenderOptions.ramp``, uploaded again only when another Ramp object comes."""
        if self._ramp is None or self._ramp[0] is not ramp:
            if self._ramp is not None:
                self._ramp[1].release()
            self._ramp = ramp, self._ramp_texture(None, ramp)
        return self._ramp[1]

    def _targets_for(self, size: tuple[int, int], samples: int) -> _Targets:
        if self._targets is not None and (self._targets.size, self._targets.samples) == (size, samples):
            return self._targets
        if self._targets is not None:
            for resource in self._targets.resources:
                resource.release()
        ctx = self.ctx
        color = ctx.renderbuffer(size, 4, samples=samples, dtype="f4")
        normal = ctx.renderbuffer(size, 4, samples=samples, dtype="f2")
        depth = ctx.depth_renderbuffer(size, samples=samples)
        normal_texture = ctx.texture(size, 4, dtype="f2")
        depth_texture = ctx.depth_texture(size)
        depth_texture.compare_func = ""  # read depth values, not shadow comparisons
        resolved_texture = ctx.texture(size, 4, dtype="f4")
        output = ctx.renderbuffer(size, 4, dtype="u1")
        for texture in (normal_texture, depth_texture, resolved_texture):
            texture.filter = (self._mgl.NEAREST, self._mgl.NEAREST)
        framebuffers = dict(
            scene=ctx.framebuffer([color, normal], depth),
            color=ctx.framebuffer([color], depth),
            color_only=ctx.framebuffer([color]),
            normal=ctx.framebuffer([normal], depth),
            edge_inputs=ctx.framebuffer([normal_texture], depth_texture),
            resolved=ctx.framebuffer([resolved_texture]),
            output=ctx.framebuffer([output]),
        )
        textures = dict(normal_texture=normal_texture, depth_texture=depth_texture, resolved_texture=resolved_texture)
        resources = [*framebuffers.values(), *textures.values(), color, normal, depth, output]
        self._targets = _Targets(size, samples, resources=resources, **framebuffers, **textures)
        return self._targets


_gl_functions: dict[str, Any] = {}


def _gl_call(name: str) -> None:
    """Call the argument-less GL function ``name`` (glFlush, glFinish: moderngl has no flush) on the current context
    through ctypes, which lets go of the GIL meanwhile (moderngl's calls hold it, so a wait for llvmpipe's threads
    inside them stops every other Python thread). Looked up once through eglGetProcAddress; a no-op where that
    cannot be done."""
    if name not in _gl_functions:
        import ctypes
        import ctypes.util

        function = None
        library = ctypes.util.find_library("EGL")
        if library is not None:
            lookup = ctypes.CDLL(library).eglGetProcAddress
            lookup.restype, lookup.argtypes = ctypes.c_void_p, [ctypes.c_char_p]
            address = lookup(name.encode())
            function = ctypes.CFUNCTYPE(None)(address) if address else None
        _gl_functions[name] = function
    if _gl_functions[name] is not None:
        _gl_functions[name]()


def _glsl_literal(value) -> str:
    """A switch's value as a GLSL constant: bool, int, float (float32, exactly) or a 3-tuple of floats (vec3)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(float(np.float32(value)))
    return "vec3(" + ", ".join(_glsl_literal(float(v)) for v in value) + ")"


def _check_options(options: RenderOptions, max_samples: int) -> tuple[int, int]:
    """Validate ``options``; returns (width, height)."""
    width, height = (int(v) for v in options.size)
    require(1 <= width <= 16384 and 1 <= height <= 16384, f"image size must be 1..16384 pixels, got {options.size}")
    unknown = set(options.outlines) - set(OUTLINE_MODES)
    require(not unknown, f"unknown outline mode {', '.join(sorted(unknown))} (use {', '.join(OUTLINE_MODES)})")
    require(options.outline_width_space in ("screen", "world"),
            f"outline_width_space must be 'screen' or 'world', got {options.outline_width_space!r}")
    require(options.edge_operator in EDGE_OPERATORS,
            f"edge operator must be one of {', '.join(EDGE_OPERATORS)}, got {options.edge_operator!r}")
    require(options.normals in ("none", "normal", "outline"),
            f"normals must be 'none', 'normal' or 'outline', got {options.normals!r}")
    require(int(options.bands) >= 0, f"bands must be >= 0, got {options.bands}")
    require(options.samples is None or 0 <= int(options.samples) <= max_samples,
            f"MSAA samples must be 0..{max_samples} on this OpenGL driver, got {options.samples}")
    light = np.asarray(options.light_direction, dtype=np.float64)
    require(light.shape == (3,) and bool(np.isfinite(light).all()) and float(np.linalg.norm(light)) > 0.0,
            "light direction must be three finite numbers, not all zero")
    return width, height


#: :func:`auto_samples` turns MSAA off above this many surface triangles per image pixel.
AUTO_MSAA_DENSITY = 0.5


def auto_samples(triangles: int, pixels: int, max_samples: int) -> int:
    """MSAA samples for ``RenderOptions.samples = None``: 4 (at most the driver's ``max_samples``) while the scene
    has at most :data:`AUTO_MSAA_DENSITY` surface triangles per pixel of the image, else 0.

    llvmpipe rasterises every sample of every triangle, so 4x MSAA costs a fixed amount per triangle drawn (about
    0.3 us per triangle and pass on 2 cores), whatever the triangle covers: on 1,310,720 triangles at 1024x1024 a
    frame with the hull outline takes 1.05 s instead of 0.36 s. Where triangles are smaller than two pixels,
    that buys little; below the density the cost is at most a few tenths of a second.
    """
    if triangles > AUTO_MSAA_DENSITY * pixels:
        return 0
    return min(4, int(max_samples))


_shared: list[Renderer] = []


def get_renderer() -> Renderer:
    """The process-wide :class:`Renderer` (one context, programs compiled once).

    Its context is made anew when it stopped working (see :meth:`Renderer.upload`): VTK (pyvista) terminates the
    process's EGL display when one of its offscreen windows closes, which invalidates every other EGL context.
    """
    if not _shared:
        _shared.append(Renderer())
    return _shared[0]


def render(items: Sequence[DrawItem], camera: Camera, options: RenderOptions | None = None) -> np.ndarray:
    """Upload ``items``, draw them once with the shared renderer and free them: (H, W, 4) uint8 sRGB image."""
    renderer = get_renderer()
    scene = renderer.upload(items)
    try:
        return renderer.render(scene, camera, options)
    finally:
        scene.release()
