"""The rendered camera's ray engine: Embree, traced in packets of 16 rays.

embreex, the maintained Python binding of Embree, traces one ray per call into Embree
(``rtcIntersect1``). A camera image is thousands of coherent rays from one point, for
which Embree's packet entry point (``rtcIntersect16``) is about twice as fast. So
:class:`RayScene` builds its scene directly with the Embree 4 library that the embreex
wheel installs (through ctypes) and traces a whole image in one numba loop that calls
``rtcIntersect16``, with no Python between the packets.

Where that library cannot be used (an embreex built against another Embree, or one
whose library fails the known-answer check at start-up), the scene is an embreex scene
and the rays go through embreex's own ``run``; both engines give the same hits (tested on
a rendered orchard). :attr:`RayScene.engine` says which one runs.

Embree's C types used here (``embree4/rtcore_ray.h``): a ``RTCRayHit16`` is twelve
16-float ray arrays (origin, ``tnear``, direction, ``time``, ``tfar``, ``mask``, ``id``,
``flags``) then the hit arrays (normal, ``u``, ``v``, ``primID``, ``geomID``, instance
ids), 64-byte aligned; the valid mask is sixteen int32 (-1: trace this ray).
"""

from __future__ import annotations

import ctypes
import functools
import importlib.util
import os
from pathlib import Path

import numpy as np

from ipp3d._jit_cache import jit
from ipp3d.errors import ConfigError

PACKET = 16
"""Rays per Embree packet."""
_ALIGN = 64
"""Byte alignment Embree needs for a 16-ray packet and its valid mask."""
_PACKET_BYTES = 40 * 4 * PACKET
"""Bytes reserved for one ``RTCRayHit16`` (21 arrays of 16 words, plus room for the
optional instance-primitive ids of some builds)."""
_INVALID_ID = 0xFFFFFFFF
"""Embree's ``RTC_INVALID_GEOMETRY_ID``."""
# word offsets (in 16-word arrays) inside a RTCRayHit16
_ORG_X, _ORG_Y, _ORG_Z, _TNEAR, _DIR_X, _DIR_Y, _DIR_Z, _TIME = range(8)
_TFAR, _MASK, _ID, _FLAGS = range(8, 12)
_PRIM_ID, _GEOM_ID = 12 + 5, 12 + 6
# Embree enum values (rtcore_common.h, rtcore_buffer.h, rtcore_geometry.h, rtcore_device.h)
_GEOMETRY_TRIANGLE = 0
_BUFFER_INDEX, _BUFFER_VERTEX = 0, 1
_FORMAT_UINT3, _FORMAT_FLOAT3 = 0x5003, 0x9003
_BUILD_QUALITY_MEDIUM = 1
_PROPERTY_VERSION_MAJOR = 1
_EMBREE_MAJOR = 4


def _aligned(nbytes: int) -> np.ndarray:
    """A zeroed uint8 buffer of ``nbytes`` starting on a 64-byte boundary."""
    raw = np.zeros(nbytes + _ALIGN, dtype=np.uint8)
    offset = (-raw.ctypes.data) % _ALIGN
    return raw[offset : offset + nbytes]


def _library_candidates() -> list[str]:
    """Paths where an embreex wheel keeps its Embree 4 library (Linux, macOS, Windows)."""
    try:
        import embreex
    except ImportError:
        return []
    here = Path(embreex.__file__).parent
    folders = (here.parent / "embreex.libs", here / ".dylibs", here)
    return sorted({str(p) for folder in folders for p in folder.glob("*embree4*")})


class _Embree:
    """The Embree 4 C functions this module calls, bound once per process."""

    def __init__(self, path: str) -> None:
        lib = ctypes.CDLL(path)
        ptr, u64 = ctypes.c_void_p, ctypes.c_uint64

        def bind(name: str, restype, *argtypes):
            fn = getattr(lib, name)
            fn.restype = restype
            fn.argtypes = list(argtypes)
            return fn

        self.new_device = bind("rtcNewDevice", ptr, ctypes.c_char_p)
        self.device_property = bind("rtcGetDeviceProperty", ctypes.c_ssize_t, ptr, ctypes.c_int)
        self.device_error = bind("rtcGetDeviceError", ctypes.c_int, ptr)
        self.new_scene = bind("rtcNewScene", ptr, ptr)
        self.build_quality = bind("rtcSetSceneBuildQuality", None, ptr, ctypes.c_int)
        self.new_geometry = bind("rtcNewGeometry", ptr, ptr, ctypes.c_int)
        self.new_buffer = bind(
            "rtcSetNewGeometryBuffer",
            ptr,
            ptr,
            ctypes.c_int,
            ctypes.c_uint,
            ctypes.c_int,
            ctypes.c_size_t,
            ctypes.c_size_t,
        )
        self.commit_geometry = bind("rtcCommitGeometry", None, ptr)
        self.attach_geometry = bind("rtcAttachGeometry", ctypes.c_uint, ptr, ptr)
        self.release_geometry = bind("rtcReleaseGeometry", None, ptr)
        self.commit_scene = bind("rtcCommitScene", None, ptr)
        self.release_scene = bind("rtcReleaseScene", None, ptr)
        # pointers as integers, so the numba loop can pass addresses
        self.intersect16 = bind("rtcIntersect16", None, u64, u64, u64, u64)
        self.device = self.new_device(None)
        if not self.device:
            raise OSError("rtcNewDevice failed")
        if self.device_property(self.device, _PROPERTY_VERSION_MAJOR) != _EMBREE_MAJOR:
            raise OSError("not an Embree 4 library")
        self.trace = _make_tracer(self.intersect16)

    def scene(self, vertices: np.ndarray, faces: np.ndarray) -> int:
        """A committed scene of one triangle mesh (its handle, as an integer)."""
        scene = self.new_scene(self.device)
        self.build_quality(scene, _BUILD_QUALITY_MEDIUM)
        geometry = self.new_geometry(self.device, _GEOMETRY_TRIANGLE)
        v = np.ascontiguousarray(vertices, dtype=np.float32)
        f = np.ascontiguousarray(faces, dtype=np.uint32)
        vb = self.new_buffer(geometry, _BUFFER_VERTEX, 0, _FORMAT_FLOAT3, 12, len(v))
        fb = self.new_buffer(geometry, _BUFFER_INDEX, 0, _FORMAT_UINT3, 12, len(f))
        if not vb or not fb:
            raise OSError(
                f"Embree could not allocate the mesh (error {self.device_error(self.device)})"
            )
        ctypes.memmove(vb, v.ctypes.data, v.nbytes)
        ctypes.memmove(fb, f.ctypes.data, f.nbytes)
        self.commit_geometry(geometry)
        self.attach_geometry(scene, geometry)
        self.release_geometry(geometry)
        self.commit_scene(scene)
        error = self.device_error(self.device)
        if error:
            self.release_scene(scene)
            raise OSError(f"Embree error {error} building the scene")
        return int(scene)


def _make_tracer(intersect16):
    """The numba loop that traces rays in packets through ``intersect16`` (rtcIntersect16).

    ctypes functions are compiled in as constants, so this kernel is compiled per process
    (not cached)."""

    @jit(nogil=True, cache=False)
    def trace(scene, packet, valid, origin, dirs, max_range, labels, miss, ranges, out):
        words = packet.view(np.float32)
        ids = packet.view(np.uint32)
        packet_addr = packet.ctypes.data
        valid_addr = valid.ctypes.data
        n = dirs.shape[0]
        for start in range(0, n, PACKET):
            m = min(PACKET, n - start)
            for k in range(PACKET):
                if k < m:
                    valid[k] = -1
                    j = start + k
                    words[_ORG_X * PACKET + k] = origin[0]
                    words[_ORG_Y * PACKET + k] = origin[1]
                    words[_ORG_Z * PACKET + k] = origin[2]
                    words[_TNEAR * PACKET + k] = 0.0
                    words[_DIR_X * PACKET + k] = dirs[j, 0]
                    words[_DIR_Y * PACKET + k] = dirs[j, 1]
                    words[_DIR_Z * PACKET + k] = dirs[j, 2]
                    words[_TIME * PACKET + k] = 0.0
                    words[_TFAR * PACKET + k] = max_range
                    ids[_MASK * PACKET + k] = _INVALID_ID
                    ids[_ID * PACKET + k] = 0
                    ids[_FLAGS * PACKET + k] = 0
                    ids[_PRIM_ID * PACKET + k] = _INVALID_ID
                    ids[_GEOM_ID * PACKET + k] = _INVALID_ID
                else:
                    valid[k] = 0
            intersect16(valid_addr, scene, packet_addr, 0)
            for k in range(m):
                j = start + k
                if ids[_GEOM_ID * PACKET + k] != _INVALID_ID:
                    ranges[j] = words[_TFAR * PACKET + k]
                    out[j] = labels[ids[_PRIM_ID * PACKET + k]]
                else:
                    ranges[j] = np.inf
                    out[j] = miss

    return trace


def _embree() -> _Embree | None:
    """The process's Embree 4 binding, or None where the library cannot be used.

    Keyed by process id: a process forked from one that already had a device builds its
    scenes on a device of its own (Embree's build threads do not survive a fork)."""
    return _embree_of_process(os.getpid())


@functools.cache
def _embree_of_process(pid: int) -> _Embree | None:
    """:func:`_embree` of process ``pid``."""
    for path in _library_candidates():
        try:
            embree = _Embree(path)
        except (OSError, AttributeError):
            continue
        if _passes_known_answer(embree):
            return embree
    return None


def _passes_known_answer(embree: _Embree) -> bool:
    """Whether one packet against a single triangle hits and misses where it must (a
    check that this library's ray layout is the one this module writes)."""
    vertices = np.array([[1.0, -1.0, -1.0], [1.0, 1.0, -1.0], [1.0, 0.0, 1.0]])
    try:
        scene = embree.scene(vertices, np.array([[0, 1, 2]]))
    except OSError:
        return False
    try:
        dirs = np.zeros((PACKET + 1, 3), dtype=np.float32)
        dirs[:, 0] = 1.0
        dirs[1::2, 2] = 3.0  # odd rays pass above the triangle
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        ranges = np.empty(len(dirs))
        out = np.empty(len(dirs), dtype=np.int64)
        embree.trace(
            scene,
            _aligned(_PACKET_BYTES),
            _aligned(4 * PACKET).view(np.int32),
            np.zeros(3, dtype=np.float32),
            dirs,
            np.float32(10.0),
            np.array([7], dtype=np.int64),
            np.int64(-5),
            ranges,
            out,
        )
    finally:
        embree.release_scene(scene)
    even = np.arange(len(dirs)) % 2 == 0
    return bool(
        np.all(out[even] == 7)
        and np.allclose(ranges[even], 1.0, atol=1e-5)
        and np.all(out[~even] == -5)
        and np.all(np.isinf(ranges[~even]))
    )


class RayScene:
    """A triangle mesh to cast rays at, each triangle carrying an integer label.

    ``engine`` picks the ray engine: ``"auto"`` (Embree packets where possible, else
    embreex), ``"packets"`` (ConfigError where not possible) or ``"embreex"``.
    """

    def __init__(
        self, vertices: np.ndarray, faces: np.ndarray, labels: np.ndarray, engine: str = "auto"
    ) -> None:
        if engine not in ("auto", "packets", "embreex"):
            raise ConfigError(f"ray engine must be auto, packets or embreex, not {engine!r}")
        if importlib.util.find_spec("embreex") is None:
            raise ConfigError(
                "the rendered camera needs trimesh and embreex: pip install 'ipp3d[render]'"
            )
        self.labels = np.ascontiguousarray(labels, dtype=np.int64)
        self.n_faces = len(faces)
        self._embree = _embree() if engine != "embreex" else None
        if engine == "packets" and self._embree is None:
            raise ConfigError("no usable Embree 4 library in this embreex installation")
        self._scene = 0
        self._embreex = None
        if not self.n_faces:
            self.engine = "none"
        elif self._embree is not None:
            self._scene = self._embree.scene(vertices, faces)
            self.engine = "packets"
            self._packet = _aligned(_PACKET_BYTES)
            self._valid = _aligned(4 * PACKET).view(np.int32)
        else:
            self._embreex = _embreex_scene(np.asarray(vertices)[np.asarray(faces)])
            self.engine = "embreex"

    def cast(
        self, origin: np.ndarray, dirs: np.ndarray, max_range: float, miss: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Rays from ``origin`` along the unit ``dirs`` (``N x 3`` float32): the distance
        to the first triangle within ``max_range`` (inf: none) and its label (``miss``)."""
        dirs = np.ascontiguousarray(dirs, dtype=np.float32)
        n = len(dirs)
        ranges = np.empty(n, dtype=np.float64)
        out = np.empty(n, dtype=np.int64)
        if self.engine == "none":
            ranges.fill(np.inf)
            out.fill(miss)
        elif self.engine == "packets":
            assert self._embree is not None
            self._embree.trace(
                self._scene,
                self._packet,
                self._valid,
                np.asarray(origin, dtype=np.float32),
                dirs,
                np.float32(max_range),
                self.labels,
                np.int64(miss),
                ranges,
                out,
            )
        else:
            origins = np.empty((n, 3), dtype=np.float32)
            origins[:] = origin
            dists = np.full(n, max_range, dtype=np.float32)
            assert self._embreex is not None
            hits = self._embreex.run(origins, dirs, dists=dists, output=1)
            prim = np.asarray(hits["primID"], dtype=np.int64)
            tfar = np.asarray(hits["tfar"], dtype=np.float64)
            hit = (prim >= 0) & (tfar <= max_range)
            ranges[:] = np.where(hit, tfar, np.inf)
            out.fill(miss)
            out[hit] = self.labels[prim[hit]]
        return ranges, out

    def __del__(self) -> None:
        scene, embree = getattr(self, "_scene", 0), getattr(self, "_embree", None)
        if scene and embree is not None:
            embree.release_scene(scene)
            self._scene = 0


def _embreex_scene(triangles: np.ndarray):
    """An embreex scene of the ``F x 3 x 3`` triangles."""
    from embreex import rtcore_scene
    from embreex.mesh_construction import TriangleMesh

    scene = rtcore_scene.EmbreeScene()
    TriangleMesh(scene, np.ascontiguousarray(triangles, dtype=np.float32))
    return scene
