"""Fused numba kernels: transform, project, sample the image, vote — and score the histograms.

Layout, chosen for memory traffic: points are float32 in structure-of-arrays form, ``P3``
(3, N) = x, y, z rows (a vectorisable stream of 12 bytes a point), reflectivity a
precomputed uint8 bin (1 byte), images uint16 fixed point in grey-bin units (2 bytes a
pixel, half of float32: an image of 1242 x 375 pixels, 0.9 MB, then fits in a core's L2;
:func:`quantise_image` makes them). Points of every scan–image pair are concatenated;
``starts`` (n_pairs + 1,) delimits them, and each pair has its own transform (per
candidate), pinhole intrinsics and image (a slice of one flat buffer). Several candidate
transforms are evaluated in one pass: a chunk of points is read from memory once and
reused from L1 by every candidate, which is what a finite-difference gradient or a compass
search needs.

Per chunk and candidate, two stages:

1. projection (branch-free, vectorised by the compiler; for several candidates 512-bit
   vectors where the CPU has them): pixel index, bilinear weights and histogram row of
   every point, row -1 for points that do not vote, into the four rows of one int32 buffer;
2. gather and vote (integer only): the bilinear sample, the soft bin, one integer add.
   The image lines of points a little ahead are prefetched into L2 (the images do not
   all fit in cache; an L2 hint measured faster than an L1 hint, which competes with the
   histogram and the stage-1 buffers for L1). As one scalar loop (one candidate) it is
   bound by its instruction count (about 30 a voting point), so it reads the four rows
   from one pointer and is compiled once per fixed-point width, with the shift and mask as
   constants. For several candidates, on CPUs with AVX-512, it runs in three steps
   instead: AVX-512 gathers fetch the pixel pairs of 16 points at a time (one unaligned
   32-bit read a lane gives two neighbouring uint16 pixels, so two gathers cover the four
   bilinear neighbours), a vectorised loop turns them into cells and fractions, and a
   scalar loop of integer adds votes (the histogram pass 10-18 % faster for 13
   candidates; for one candidate the gathers were 7-9 % faster with the images in cache
   but 7-14 % slower with 10^7 points streaming from memory, so that path stays scalar).
   The same integers, so the same votes.

Fixed point, and why the histogram is exact: an image value is an integer ``I`` in units
of ``2**-k`` grey bin (``k`` = :func:`image_frac_bits`, 10 for up to 64 bins, so 1/1024 of a
bin — far finer than 8-bit source images and their noise), in [0, (ny - 1) 2**k]. The
bilinear weights are integers in units of ``2**-8`` pixel (``a = round(256 * du)`` in
[0, 256], likewise ``b``), so the sample ``g = sum I * w`` is an exact integer in units of
``2**-fb`` bin, ``fb = k + 16``, in [0, (ny - 1) 2**fb]: its lower bin is ``g >> fb``, its
soft-vote fraction the low ``fb`` bits, both exact, with no float-to-int conversion and no
clamp (the top grey value has fraction 0). The kernel packs a vote into one int64 add
(count in the high bits, the fraction in the low ones); every histogram sum is an integer
in units of ``2**-fb``, exact in float64 in any order while a cell has fewer than
:data:`MAX_VOTES` votes, so the plain numpy reference (:mod:`camlidar.costs.reference`,
``np.bincount``) gets the same bits. The projection is written out in the same float32
operation order as the reference; only the fast-math flags that cannot change a finite
result (no NaN/inf, signed zeros) are enabled — no contraction into fused multiply-adds, no
reassociation, no approximate reciprocal.

The push-broom swathe cost (:mod:`camlidar.costs.swathe_cost`) calls the same kernels, one
image per call.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, cast

import numba
import numpy as np
from llvmlite import ir
from numba.core import cgutils, types
from numba.extending import intrinsic
from numpy.typing import NDArray

__all__ = [
    "MAX_VOTES",
    "STATISTIC_CODES",
    "WEIGHT_BITS",
    "ZMIN",
    "edge_kernel",
    "image_frac_bits",
    "kernels_use_avx512",
    "quantise_image",
    "scan_histogram_kernel",
    "statistic_kernel",
]

# Points closer than this in front of the camera do not vote (their projection is unstable).
ZMIN = np.float32(0.1)

# Bilinear weights are integers in units of 2**-WEIGHT_BITS pixel.
WEIGHT_BITS = 8

# At most this many fraction bits below a grey bin in a fixed-point image.
_MAX_IMAGE_BITS = 10

# Exact histogram sums need fewer than 2**27 votes in a cell: a sum is an integer in units
# of 2**-fb with fb <= 26, exact in float64 below 2**53 (see the module docstring).
MAX_VOTES = 1 << 27

# Statistic of :func:`statistic_kernel`: MI, chi-square, 1 - NID.
STATISTIC_CODES = {"mi": 0, "chi2": 1, "nid": 2}

_CHUNK = 2048  # points a chunk: 32 kB of stage-1 buffers (2048 measured 2-5 % faster than 1024)
_AHEAD = 128  # prefetch distance in points (enough image lines in flight to hide latency)
# The stage-1 outputs Q, A, B, R are the rows of one int32 buffer, _ROW entries apart (Q
# with the prefetch tail): stage 2 reaches all four from one pointer at constant offsets,
# which leaves the registers its loop needs free (with four arrays three pointers were
# reloaded from the stack for every point).
_ROW = _CHUNK + _AHEAD
_OFF_A = _ROW
_OFF_B = 2 * _ROW
_OFF_R = 3 * _ROW
# A packed vote: count at bit 44, fraction (< 2**26) below. Between flushes a cell's
# fraction sum stays < 2**18 * 2**26 = 2**44 and its count < 2**18 (bits 44..61).
_COUNT_SHIFT = 44
_FLUSH = 1 << 18  # points between flushes
_COUNT_ONE = np.int64(1) << _COUNT_SHIFT
_LOW_MASK = (np.int64(1) << _COUNT_SHIFT) - np.int64(1)
_FM = {"nnan", "ninf", "nsz"}


@numba.njit(cache=True, nogil=True)
def image_frac_bits(ny: int) -> int:
    """Fraction bits ``k`` below a grey bin of an ``ny``-bin fixed-point image.

    The most (up to 10) for which the top value ``(ny - 1) * 2**k`` fits in uint16: 10 up
    to 64 bins, 9 up to 128, 8 up to 256.
    """
    k = _MAX_IMAGE_BITS
    while ((ny - 1) << k) > 65535:
        k -= 1
    return k


def quantise_image(grey: NDArray[np.float32], ny: int) -> NDArray[np.uint16]:
    """(H, W) grey image in [0, 1] -> uint16 fixed point in units of ``2**-k`` grey bin.

    ``I = round(grey * (ny - 1) * 2**k)`` (float32 product, round half to even), clipped to
    [0, (ny - 1) 2**k], ``k`` = :func:`image_frac_bits` (``ny``); so ``I / 2**k`` is the
    grey value in bins, [0, ny - 1], within ``2**-(k+1)`` bin. This is the image format of
    :func:`scan_histogram_kernel` and of the numpy reference.
    """
    top = (int(ny) - 1) << int(image_frac_bits(int(ny)))
    q = np.rint(np.asarray(grey, dtype=np.float32) * np.float32(top))
    return np.ascontiguousarray(np.clip(q, 0, top).astype(np.uint16))


@intrinsic
def _prefetch_intrinsic(typingctx: Any, arr: Any, idx: Any) -> Any:
    """Hint the cache line holding ``arr[idx]`` into L2 (no effect on results)."""
    sig = types.void(arr, idx)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        aryty = signature.args[0]
        ary = context.make_array(aryty)(context, builder, args[0])
        ptr = cgutils.get_item_pointer(
            context, builder, aryty, ary, [args[1]], wraparound=False, boundscheck=False
        )
        i8p = ir.IntType(8).as_pointer()
        i32 = ir.IntType(32)
        fnty = ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.prefetch.p0")
        builder.call(fn, [builder.bitcast(ptr, i8p), i32(0), i32(2), i32(1)])  # read, L2, data
        return context.get_dummy_value()

    return sig, codegen


# As seen from compiled code: _prefetch(array, index).
_prefetch = cast("Callable[[Any, Any], None]", _prefetch_intrinsic)


@intrinsic
def _wide_vectors_intrinsic(typingctx: Any) -> Any:
    """Let the compiler use 512-bit vectors in the calling function (no effect on results).

    On CPUs with AVX-512 LLVM still prefers 256-bit vectors unless a function asks for
    more; the vectorised projection of stage 1 runs faster 16 lanes wide (elementwise IEEE
    operations in the same order, no reductions: the same bits at any width). Where the
    CPU has no 512-bit vectors the request is ignored.
    """
    sig = types.void()

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        # LLVM's per-function string attribute; llvmlite's attribute set only admits the
        # attributes it lists by name, so it is added to the underlying set directly. Should
        # a later llvmlite store attributes otherwise, the hint is skipped: it only affects
        # speed, never a result.
        attrs = builder.function.attributes
        if isinstance(attrs, set):
            set.add(attrs, '"prefer-vector-width"="512"')
        return context.get_dummy_value()

    return sig, codegen


# As seen from compiled code: _wide_vectors(), in the function it applies to.
_wide_vectors = cast("Callable[[], None]", _wide_vectors_intrinsic)


def _target_has_avx512(context: Any) -> bool:
    """Whether numba compiles for a CPU with AVX-512 (its target features, else the host's)."""
    feats = getattr(context.codegen(), "_tm_features", None)
    if not isinstance(feats, str):
        from llvmlite import binding

        feats = binding.get_host_cpu_features().flatten()
    return "+avx512f" in feats.split(",")


def kernels_use_avx512() -> bool:
    """Whether the kernels compile for a CPU with AVX-512 (numba's CPU target): their
    16-lane gathers are hardware gathers there, and one candidate's stage 2 the scalar loop
    (:func:`_gathered_one`); a benchmark's figures belong to this."""
    from numba.core.registry import cpu_target

    return _target_has_avx512(cpu_target.target_context)


@intrinsic
def _gathered_one_intrinsic(typingctx: Any) -> Any:
    """True (a compile-time constant) where one candidate's stage 2 is faster gathered: on
    CPUs without AVX-512, whose gathers are 16 scalar reads (AVX2, 10^6 KITTI-like points:
    the histogram pass 200 M points a CPU-second gathered, 158 through the scalar loop).
    With AVX-512 the scalar loop stays (it measured faster there)."""
    sig = types.boolean()

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return ir.Constant(ir.IntType(1), int(not _target_has_avx512(context)))

    return sig, codegen


# As seen from compiled code: _gathered_one() -> bool.
_gathered_one = cast("Callable[[], bool]", _gathered_one_intrinsic)


def _gather16(context: Any, builder: Any, base: Any, idx: Any,
              reads: tuple[tuple[Any, Any], ...], scale: int) -> None:
    """Emit, for each ``(add, dst)`` of ``reads``, ``dst[i] = the 32 bits at base + (idx[i] +
    add) * scale bytes``, i = 0..15 (``add`` an i32 value or None).

    ``base`` an i8 pointer, ``idx`` and each ``dst`` pointers to 16 int32 / 32-bit lanes; the
    indices are read once, before any store, so a ``dst`` may be ``idx``. With AVX-512 one
    16-lane dword gather a read; else 16 scalar reads, at the alignment ``scale`` gives (2:
    unaligned pairs of uint16 pixels). The same values either way.
    """
    i32 = ir.IntType(32)
    v16 = ir.VectorType(i32, 16)
    if _target_has_avx512(context):
        qv = builder.load(builder.bitcast(idx, v16.as_pointer()), align=4)
        fnty = ir.FunctionType(v16, [v16, ir.IntType(8).as_pointer(), v16, ir.IntType(16), i32])
        fn = cgutils.get_or_insert_function(builder.module, fnty,
                                            "llvm.x86.avx512.gather.dpi.512")
        got = []
        for add, _ in reads:
            iv = qv
            if add is not None:
                av = builder.insert_element(ir.Constant(v16, ir.Undefined), add,
                                            ir.Constant(i32, 0))
                av = builder.shuffle_vector(av, ir.Constant(v16, ir.Undefined),
                                            ir.Constant(v16, [0] * 16))
                iv = builder.add(qv, av)
            got.append(builder.call(fn, [ir.Constant(v16, [0] * 16), base, iv,
                                         ir.Constant(ir.IntType(16), -1),
                                         ir.Constant(i32, scale)]))
        for g, (_, dst) in zip(got, reads, strict=True):
            builder.store(g, builder.bitcast(dst, v16.as_pointer()), align=4)
        return
    for i in range(16):
        lane = ir.Constant(i32, i)
        q = builder.load(builder.gep(idx, [lane]))
        for add, dst in reads:
            qa = q if add is None else builder.add(q, add)
            off = builder.sext(builder.mul(qa, ir.Constant(i32, scale)), ir.IntType(64))
            val = builder.load(builder.bitcast(builder.gep(base, [off]), i32.as_pointer()),
                               align=scale)
            builder.store(val, builder.bitcast(builder.gep(dst, [lane]), i32.as_pointer()))


def _lane_pointer(context: Any, builder: Any, aryty: Any, ary: Any, r: Any) -> Any:
    """Pointer to element ``r`` of a 1-D array argument of an intrinsic."""
    arr = context.make_array(aryty)(context, builder, ary)
    return cgutils.get_item_pointer(context, builder, aryty, arr, [r], wraparound=False,
                                    boundscheck=False)


def _data_pointer(context: Any, builder: Any, aryty: Any, ary: Any) -> Any:
    """An array argument's data as an i8 pointer."""
    arr = context.make_array(aryty)(context, builder, ary)
    return builder.bitcast(arr.data, ir.IntType(8).as_pointer())


@intrinsic
def _gather_pixel_pairs_intrinsic(typingctx: Any, im: Any, buf: Any, r: Any, W: Any,
                                  P1: Any) -> Any:
    """For the 16 points r..r+15 of a chunk: the pixel pairs of both bilinear rows.

    ``buf[r + i]`` holds a pixel index q (row Q of the stage-1 buffer); the 32 bits at
    ``im[q]`` (pixels q and q + 1, little-endian) replace it, and those at ``im[q + W]``
    (the row below) go to ``P1[r + i]``. Every q must lie in [0, W * H - W - 1). With AVX-512
    two 16-lane dword gathers (scale 2: one unaligned 32-bit read per lane), else 32 scalar
    reads; the same values either way (little-endian: pixel q in the low half).
    """
    sig = types.void(im, buf, r, W, P1)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        imty, bty, _, _, pty = signature.args
        base = _data_pointer(context, builder, imty, args[0])
        qp = _lane_pointer(context, builder, bty, args[1], args[2])
        pp = _lane_pointer(context, builder, pty, args[4], args[2])
        w32 = builder.trunc(args[3], ir.IntType(32))
        _gather16(context, builder, base, qp, ((None, qp), (w32, pp)), 2)
        return context.get_dummy_value()

    return sig, codegen


# As seen from compiled code: _gather_pixel_pairs(im, buf, r, W, P1).
_gather_pixel_pairs = cast("Callable[[Any, Any, Any, Any, Any], None]",
                           _gather_pixel_pairs_intrinsic)


@intrinsic
def _gather_floats_intrinsic(typingctx: Any, im: Any, Q: Any, r: Any, d: Any,
                             out: Any) -> Any:
    """For the 16 points r..r+15 of a chunk: ``out[r + i] = im[Q[r + i] + d]``.

    ``im`` float32 pixels, ``Q`` int32 pixel indices; every ``Q + d`` must lie in ``im``.
    With AVX-512 one 16-lane dword gather, else 16 scalar reads; the same values.
    """
    sig = types.void(im, Q, r, d, out)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        imty, qty, _, _, oty = signature.args
        base = _data_pointer(context, builder, imty, args[0])
        qp = _lane_pointer(context, builder, qty, args[1], args[2])
        op = _lane_pointer(context, builder, oty, args[4], args[2])
        _gather16(context, builder, base, qp, ((builder.trunc(args[3], ir.IntType(32)), op),), 4)
        return context.get_dummy_value()

    return sig, codegen


# As seen from compiled code: _gather_floats(im, Q, r, d, out).
_gather_floats = cast("Callable[[Any, Any, Any, Any, Any], None]", _gather_floats_intrinsic)


@numba.njit(cache=True, nogil=True, boundscheck=False, fastmath=_FM, inline="always")
def _project_chunk(
    X: NDArray[np.float32],
    Y: NDArray[np.float32],
    Z: NDArray[np.float32],
    xb: NDArray[np.uint8],
    Tk: NDArray[np.float32],
    fx: np.float32,
    fy: np.float32,
    cx: np.float32,
    cy: np.float32,
    W: int,
    H: int,
    ny: int,
    Q: NDArray[np.int32],
    A: NDArray[np.int32],
    B: NDArray[np.int32],
    R: NDArray[np.int32],
) -> None:
    """Stage 1 for the points of a chunk (slices, so the loop index starts at 0).

    Out: ``Q`` flat pixel index of the top-left bilinear neighbour, ``A``, ``B`` the
    bilinear weights along u and v (units of 2**-WEIGHT_BITS pixel, in [0, 2**WEIGHT_BITS]),
    ``R`` the histogram row offset ``xbin * ny`` or -1 when the point is behind the camera
    or outside the image (its Q, A, B are then harmless).
    """
    t00 = Tk[0, 0]
    t01 = Tk[0, 1]
    t02 = Tk[0, 2]
    t03 = Tk[0, 3]
    t10 = Tk[1, 0]
    t11 = Tk[1, 1]
    t12 = Tk[1, 2]
    t13 = Tk[1, 3]
    t20 = Tk[2, 0]
    t21 = Tk[2, 1]
    t22 = Tk[2, 2]
    t23 = Tk[2, 3]
    zero = np.float32(0.0)
    one = np.float32(1.0)
    half = np.float32(0.5)
    wscale = np.float32(1 << WEIGHT_BITS)
    umax = np.float32(W - 1)
    vmax = np.float32(H - 1)
    w32 = np.int32(W)
    u0max = np.int32(W - 2)
    ny32 = np.int32(ny)
    for r in range(X.shape[0]):
        px = X[r]
        py = Y[r]
        pz = Z[r]
        z = t20 * px + t21 * py + t22 * pz + t23
        x = t00 * px + t01 * py + t02 * pz + t03
        y = t10 * px + t11 * py + t12 * pz + t13
        iz = one / max(z, ZMIN)  # equals 1 / z for every point that votes
        u = fx * (x * iz) + cx
        v = fy * (y * iz) + cy
        ok = (z > ZMIN) & (u >= zero) & (u < umax) & (v >= zero) & (v < vmax)
        # Clamped copies keep every index in bounds; for voting points they equal u, v.
        uc = min(max(u, zero), umax)
        vc = min(max(v, zero), vmax)
        u0 = min(np.int32(uc), u0max)
        v0 = min(np.int32(vc), np.int32(H - 2))
        # Rounded (not truncated) weights: no bias of half a weight step in the position.
        A[r] = np.int32((uc - np.float32(u0)) * wscale + half)
        B[r] = np.int32((vc - np.float32(v0)) * wscale + half)
        # Pixel 0 for points that do not vote: the gathered stage 2 reads every point's
        # pixels, and a non-finite candidate would give u0, v0 from a NaN conversion.
        # Written as products with the 0/1 mask, not as selects: the same values, but with
        # selects LLVM (llvmlite 0.50) left this loop scalar, compiled for AVX2 and for
        # AVX-512 CPUs alike (stage 1 alone on an AVX2 CPU: 93 M points a CPU-second, 790
        # as products).
        keep = np.int32(ok)
        Q[r] = (v0 * w32 + u0) * keep
        R[r] = (np.int32(xb[r]) * ny32 + np.int32(1)) * keep - np.int32(1)


@numba.njit(cache=True, nogil=True, boundscheck=False, inline="always")
def _vote_point(
    im: NDArray[np.uint16],
    ww: np.uint64,
    buf: NDArray[np.int32],
    r: int,
    soft: bool,
    fb: int,
    acc: NDArray[np.int64],
) -> None:
    """Stage 2 for point ``r`` of a chunk: bilinear sample and packed vote, if it votes.

    Integer arithmetic only: ``g0``, ``g1`` interpolate along u in units of 2**-(k+8)
    bin, ``g`` along v in units of 2**-fb. ``buf`` holds the stage-1 rows Q, A, B, R.
    """
    row = buf[_OFF_R + r]
    if row >= 0:
        one_u = np.uint64(1)
        q = np.uint64(buf[r])
        a = np.int64(buf[_OFF_A + r])
        b = np.int64(buf[_OFF_B + r])
        i00 = np.int64(im[q])
        i01 = np.int64(im[q + one_u])
        i10 = np.int64(im[q + ww])
        i11 = np.int64(im[q + ww + one_u])
        g0 = (i00 << WEIGHT_BITS) + (i01 - i00) * a
        g1 = (i10 << WEIGHT_BITS) + (i11 - i10) * a
        g = (g0 << WEIGHT_BITS) + (g1 - g0) * b
        if soft:
            # Lower bin g >> fb (0..ny-1) in the row, the fraction (low fb bits) packed
            # beside the count.
            low_mask = (np.int64(1) << fb) - np.int64(1)
            acc[np.uint64(row + (g >> fb))] += _COUNT_ONE + (g & low_mask)
        else:
            half = np.int64(1) << (fb - 1)
            acc[np.uint64(row + ((g + half) >> fb))] += _COUNT_ONE


@numba.njit(cache=True, nogil=True, boundscheck=False, inline="always")
def _vote_loop(
    im: NDArray[np.uint16],
    W: int,
    n: int,
    buf: NDArray[np.int32],
    soft: bool,
    ahead: int,
    fb: int,
    acc: NDArray[np.int64],
) -> None:
    """Stage 2 for the ``n`` points of a chunk (see :func:`_vote_point`).

    ``ahead`` > 0 prefetches the image lines of the point that many places ahead (the first
    candidate; the others find the lines in cache); row Q of ``buf`` then holds
    ``n + ahead`` entries. Without prefetch the loop is unrolled by two (fewer loop
    instructions a point: the vote loop alone 3-5 % faster, 1-2 % for 13 candidates).
    """
    ww = np.uint64(W)
    if ahead > 0:
        one_u = np.uint64(1)
        for r in range(n):
            qa = np.uint64(buf[r + ahead])
            _prefetch(im, qa)
            _prefetch(im, qa + ww + one_u)
            _vote_point(im, ww, buf, r, soft, fb, acc)
    else:
        r = 0
        while r + 2 <= n:
            _vote_point(im, ww, buf, r, soft, fb, acc)
            _vote_point(im, ww, buf, r + 1, soft, fb, acc)
            r += 2
        if r < n:
            _vote_point(im, ww, buf, r, soft, fb, acc)


# Stage 2 compiled once per fraction width fb (26, 25, 24: up to 64, 128, 256 grey bins), so
# that the shift and the mask are constants and free two more registers; not inlined into
# the kernel: as functions of their own the loops keep their values in registers and the
# compiler specialises them on ``soft`` and ``ahead`` outside the loop.
@numba.njit(cache=True, nogil=True, boundscheck=False)
def _vote_chunk_fb26(im: NDArray[np.uint16], W: int, n: int, buf: NDArray[np.int32],
                     soft: bool, ahead: int, acc: NDArray[np.int64]) -> None:
    _vote_loop(im, W, n, buf, soft, ahead, 26, acc)


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _vote_chunk_fb25(im: NDArray[np.uint16], W: int, n: int, buf: NDArray[np.int32],
                     soft: bool, ahead: int, acc: NDArray[np.int64]) -> None:
    _vote_loop(im, W, n, buf, soft, ahead, 25, acc)


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _vote_chunk_fb24(im: NDArray[np.uint16], W: int, n: int, buf: NDArray[np.int32],
                     soft: bool, ahead: int, acc: NDArray[np.int64]) -> None:
    _vote_loop(im, W, n, buf, soft, ahead, 24, acc)


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _vote_chunk_any(im: NDArray[np.uint16], W: int, n: int, buf: NDArray[np.int32],
                    soft: bool, ahead: int, fb: int, acc: NDArray[np.int64]) -> None:
    """Stage 2 for any other fb (more than 256 grey bins)."""
    _vote_loop(im, W, n, buf, soft, ahead, fb, acc)


@numba.njit(cache=True, nogil=True, boundscheck=False, inline="always")
def _pair_sample(p0: np.uint32, p1: np.uint32, a: np.int32, b: np.int32) -> np.uint32:
    """The bilinear sample of :func:`_vote_point` from two pixel pairs, in 32 bits.

    ``g0``, ``g1`` are below 2**24 in magnitude and ``g`` < 2**32 (``(ny - 1) 2**k`` <=
    65535; so is ``g`` plus half a bin), so the unsigned 32-bit ``g``, exact modulo 2**32,
    is exact.
    """
    lo16 = np.uint32(0xFFFF)
    sixteen = np.uint32(16)
    wb = np.int32(WEIGHT_BITS)
    i00 = np.int32(p0 & lo16)
    i01 = np.int32(p0 >> sixteen)
    i10 = np.int32(p1 & lo16)
    i11 = np.int32(p1 >> sixteen)
    g0 = np.int32((i00 << wb) + (i01 - i00) * a)
    g1 = np.int32((i10 << wb) + (i11 - i10) * a)
    return np.uint32(np.uint32(g0) * np.uint32(1 << wb) + np.uint32(g1 - g0) * np.uint32(b))


@numba.njit(cache=True, nogil=True, boundscheck=False, inline="always")
def _votes_from_pairs(n: int, buf: NDArray[np.int32], P1: NDArray[np.uint32], soft: bool,
                      fb: int) -> None:
    """Stage 2b: each point's vote from its gathered pixel pairs (vectorised, no branches).

    In: row Q of ``buf`` holds the top pixel pair (``_gather_pixel_pairs``), ``P1`` the
    bottom one, rows A, B, R the weights and histogram row. Out: row R the cell (row plus
    lower or nearest bin; -1 where the point does not vote), row A the soft-vote fraction.
    """
    shift = np.uint32(fb)
    minus = np.int32(-1)
    if soft:
        low_mask = np.uint32((1 << fb) - 1)
        for r in range(n):
            row = buf[_OFF_R + r]
            g = _pair_sample(np.uint32(buf[r]), P1[r], buf[_OFF_A + r], buf[_OFF_B + r])
            buf[_OFF_A + r] = np.int32(g & low_mask)
            buf[_OFF_R + r] = row + np.int32(g >> shift) if row >= 0 else minus
    else:
        half = np.uint32(1 << (fb - 1))
        for r in range(n):
            row = buf[_OFF_R + r]
            g = _pair_sample(np.uint32(buf[r]), P1[r], buf[_OFF_A + r], buf[_OFF_B + r])
            buf[_OFF_R + r] = row + np.int32((g + half) >> shift) if row >= 0 else minus


@numba.njit(cache=True, nogil=True, boundscheck=False, inline="always")
def _add_votes(n: int, buf: NDArray[np.int32], soft: bool, acc: NDArray[np.int64]) -> None:
    """Stage 2c: the packed votes of :func:`_votes_from_pairs` into ``acc`` (scalar)."""
    if soft:
        for r in range(n):
            c = buf[_OFF_R + r]
            if c >= 0:
                acc[np.uint64(c)] += _COUNT_ONE + np.int64(np.uint32(buf[_OFF_A + r]))
    else:
        for r in range(n):
            c = buf[_OFF_R + r]
            if c >= 0:
                acc[np.uint64(c)] += _COUNT_ONE


@numba.njit(cache=True, nogil=True, boundscheck=False, inline="always")
def _vote_gathered(im: NDArray[np.uint16], W: int, n: int, buf: NDArray[np.int32],
                   P1: NDArray[np.uint32], soft: bool, ahead: int, fb: int,
                   acc: NDArray[np.int64]) -> None:
    """Stage 2 for the ``n`` points of a chunk through vector gathers (the votes of
    :func:`_vote_loop`): the pixel pairs 16 points at a time, the votes vectorised, then a
    short scalar loop of integer adds. ``ahead`` > 0 prefetches image lines as there.
    Overwrites rows Q, A and R of ``buf``; ``P1`` holds at least n + 15 entries.
    """
    _wide_vectors()
    n16 = (n + 15) & ~15
    for r in range(n, n16):
        buf[r] = 0  # the last block's spare lanes read pixels 0, 1 and W, W + 1
    ww = np.uint64(W)
    one_u = np.uint64(1)
    for r in range(0, n16, 16):
        if ahead > 0:
            for i in range(16):
                qa = np.uint64(buf[r + i + ahead])
                _prefetch(im, qa)
                _prefetch(im, qa + ww + one_u)
        _gather_pixel_pairs(im, buf, r, W, P1)
    _votes_from_pairs(n, buf, P1, soft, fb)
    _add_votes(n, buf, soft, acc)


# Like the scalar stage 2, compiled once per fraction width (constant shifts and masks keep
# the vectorised vote in 32-bit lanes).
@numba.njit(cache=True, nogil=True, boundscheck=False)
def _gathered_fb26(im: NDArray[np.uint16], W: int, n: int, buf: NDArray[np.int32],
                   P1: NDArray[np.uint32], soft: bool, ahead: int,
                   acc: NDArray[np.int64]) -> None:
    _vote_gathered(im, W, n, buf, P1, soft, ahead, 26, acc)


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _gathered_fb25(im: NDArray[np.uint16], W: int, n: int, buf: NDArray[np.int32],
                   P1: NDArray[np.uint32], soft: bool, ahead: int,
                   acc: NDArray[np.int64]) -> None:
    _vote_gathered(im, W, n, buf, P1, soft, ahead, 25, acc)


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _gathered_fb24(im: NDArray[np.uint16], W: int, n: int, buf: NDArray[np.int32],
                   P1: NDArray[np.uint32], soft: bool, ahead: int,
                   acc: NDArray[np.int64]) -> None:
    _vote_gathered(im, W, n, buf, P1, soft, ahead, 24, acc)


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _gathered_any(im: NDArray[np.uint16], W: int, n: int, buf: NDArray[np.int32],
                  P1: NDArray[np.uint32], soft: bool, ahead: int, fb: int,
                  acc: NDArray[np.int64]) -> None:
    """Gathered stage 2 for any other fb (more than 256 grey bins)."""
    _vote_gathered(im, W, n, buf, P1, soft, ahead, fb, acc)


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _flush(acc: NDArray[np.int64], ny: int, fb: int, hist: NDArray[np.float64]) -> None:
    """Add packed votes ``acc`` (nx * ny,) into ``hist`` (nx, ny) and clear them.

    Cell (x, j) of ``acc`` holds the votes whose lower bin is j: their count (high bits)
    and the sum of their fractions f * 2**fb (low bits); each gave 1 - f to bin j and f to
    bin j + 1 (f = 0 in the top bin). The sums are integers, so the decoded histogram is
    exact.
    """
    nx = hist.shape[0]
    inv = 1.0 / float(np.int64(1) << fb)
    for x in range(nx):
        prev = np.int64(0)
        for j in range(ny):
            v = acc[x * ny + j]
            acc[x * ny + j] = 0
            cnt = v >> _COUNT_SHIFT
            sf = v & _LOW_MASK
            hist[x, j] += float((cnt << fb) - sf + prev) * inv
            prev = sf


def scan_histogram_kernel(
    P3: NDArray[np.float32],  # (3, N) lidar points x, y, z rows, all pairs concatenated
    xbin: NDArray[np.uint8],  # (N,) reflectivity bin of each point
    starts: NDArray[np.int64],  # (n_pairs + 1,) point offsets of the pairs
    T: NDArray[np.float32],  # (M, n_pairs, 3, 4) candidate T_cam_lidar per pair
    intr: NDArray[np.float32],  # (n_pairs, 4) fx, fy, cx, cy
    img: NDArray[np.uint16],  # flat fixed-point grey images (quantise_image with ny bins)
    img_off: NDArray[np.int64],  # (n_pairs,) offset of each image in ``img``
    img_wh: NDArray[np.int64],  # (n_pairs, 2) width, height (both >= 2)
    soft: bool,
    hist: NDArray[np.float64],  # (M, nx, ny) output, accumulated into
) -> None:
    """Accumulate the reflectivity x grey joint histogram of every candidate into ``hist``.

    Soft binning splits a vote between the two grey bins around the bilinear sample ``g``
    (in bins): 1 - f to bin floor(g), f to the next; hard binning votes into the nearest
    bin (halves round up). Image values must lie in [0, (ny - 1) 2**k] as
    :func:`quantise_image` makes them (nothing is clamped). Fewer than :data:`MAX_VOTES`
    points per call.
    """
    fb = _fraction_width(int(hist.shape[2]))
    kernels = _SCAN_MANY if T.shape[0] > 1 else _SCAN_ONE
    kernels.get(fb, kernels[0])(P3, xbin, starts, T, intr, img, img_off, img_wh, soft, hist)


@functools.cache
def _fraction_width(ny: int) -> int:
    """Fraction bits fb of a vote's bilinear sample at ``ny`` grey bins (kept per ``ny``: the
    dispatcher asks at every evaluation)."""
    return int(image_frac_bits(ny)) + 2 * WEIGHT_BITS

_ScanKernel = Callable[..., None]


def _scan_kernel(body: Callable[..., None], name: str) -> _ScanKernel:
    """``body`` compiled (and cached) under its own ``name``, as one version of the kernel."""
    body.__name__ = body.__qualname__ = name
    return cast("_ScanKernel", numba.njit(cache=True, nogil=True, boundscheck=False)(body))


# The kernel proper, one version per number of candidates (one or several) and fraction
# width fb (26, 25, 24 and any other), each compiled on first use with only its own stage 2
# (fb is a constant in its body, so the other widths' branches are pruned before typing):
# a first evaluation at 64 grey bins compiles the 26 versions alone, not all eight stage-2
# loops. For several candidates stage 1 runs 512-bit wide where the CPU has such vectors
# (4-5 % faster for 13 candidates); for one candidate the wide version was no faster with
# the points in cache and 3-4 % slower with 10^7 points streaming from memory, so it stays
# 256-bit. Stage 2 of several candidates is the gathered one everywhere (without AVX-512 its
# gathers are scalar reads, and its votes are still vectorised: 268 against 165 M
# point-candidates a CPU-second through the scalar loop for 13 candidates on an AVX2 CPU);
# of one candidate, where _gathered_one says.
def _scan_one_version(fbc: int) -> _ScanKernel:
    def scan(P3: NDArray[np.float32], xbin: NDArray[np.uint8], starts: NDArray[np.int64],
             T: NDArray[np.float32], intr: NDArray[np.float32], img: NDArray[np.uint16],
             img_off: NDArray[np.int64], img_wh: NDArray[np.int64], soft: bool,
             hist: NDArray[np.float64]) -> None:
        _scan_body(P3, xbin, starts, T, intr, img, img_off, img_wh, soft, hist,
                   _gathered_one(), fbc)

    return _scan_kernel(scan, f"_scan_one_fb{fbc}")


def _scan_many_version(fbc: int) -> _ScanKernel:
    def scan(P3: NDArray[np.float32], xbin: NDArray[np.uint8], starts: NDArray[np.int64],
             T: NDArray[np.float32], intr: NDArray[np.float32], img: NDArray[np.uint16],
             img_off: NDArray[np.int64], img_wh: NDArray[np.int64], soft: bool,
             hist: NDArray[np.float64]) -> None:
        _wide_vectors()
        _scan_body(P3, xbin, starts, T, intr, img, img_off, img_wh, soft, hist, True, fbc)

    return _scan_kernel(scan, f"_scan_many_fb{fbc}")


# fb -> version; 0 is the version for any other fb.
_SCAN_ONE = {fbc: _scan_one_version(fbc) for fbc in (26, 25, 24, 0)}
_SCAN_MANY = {fbc: _scan_many_version(fbc) for fbc in (26, 25, 24, 0)}


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _not_this_width(fb: int) -> None:
    """Never reached: the dispatcher gives each version only its own fraction width."""
    raise ValueError("scan kernel version called for another fraction width")


@numba.njit(cache=True, nogil=True, boundscheck=False, inline="always")
def _scan_body(
    P3: NDArray[np.float32],
    xbin: NDArray[np.uint8],
    starts: NDArray[np.int64],
    T: NDArray[np.float32],
    intr: NDArray[np.float32],
    img: NDArray[np.uint16],
    img_off: NDArray[np.int64],
    img_wh: NDArray[np.int64],
    soft: bool,
    hist: NDArray[np.float64],
    gathered: bool,
    fbc: int,
) -> None:
    """The body of :func:`scan_histogram_kernel` (inlined into each compiled version).

    ``gathered``: stage 2 through vector gathers (:func:`_vote_gathered`) rather than
    the scalar loop; the same votes. ``fbc``: the fraction width this version is for (26,
    25 or 24; 0 for any other), a constant of the version, so that it calls (and compiles)
    only that width's stage 2.
    """
    M = T.shape[0]
    ny = hist.shape[2]
    fb = image_frac_bits(ny) + 2 * WEIGHT_BITS
    n_pairs = starts.shape[0] - 1
    acc = np.zeros((M, hist.shape[1] * ny), dtype=np.int64)
    # Rows Q, A, B, R of the stage-1 outputs. Q has _AHEAD entries of tail: the prefetch
    # reads past the chunk without a bounds test (stale entries there are pixel indices
    # too, and a prefetch never faults).
    buf = np.zeros(4 * _ROW, dtype=np.int32)
    P1 = np.zeros(_CHUNK + 16, dtype=np.uint32)  # bottom pixel pairs (gathered stage 2)
    Q = buf[:_OFF_A]
    A = buf[_OFF_A:_OFF_B]
    B = buf[_OFF_B:_OFF_R]
    R = buf[_OFF_R:]
    X = P3[0]
    Y = P3[1]
    Z = P3[2]
    pending = 0
    for k in range(n_pairs):
        fx = intr[k, 0]
        fy = intr[k, 1]
        cx = intr[k, 2]
        cy = intr[k, 3]
        W = img_wh[k, 0]
        H = img_wh[k, 1]
        im = img[img_off[k] : img_off[k] + W * H]
        for c0 in range(starts[k], starts[k + 1], _CHUNK):
            c1 = min(c0 + _CHUNK, starts[k + 1])
            n = c1 - c0
            if pending + n > _FLUSH:
                for m in range(M):
                    _flush(acc[m], ny, fb, hist[m])
                pending = 0
            pending += n
            for m in range(M):
                _project_chunk(
                    X[c0:c1], Y[c0:c1], Z[c0:c1], xbin[c0:c1], T[m, k],
                    fx, fy, cx, cy, W, H, ny, Q, A, B, R,
                )  # fmt: skip
                ahead = _AHEAD if m == 0 else 0
                # fb == fbc always (the dispatcher picks the version by fb); the test in
                # the loop is kept because this layout measured fastest (without it the
                # one-candidate pass was 4-9 % slower). Its other arm raises, never
                # reached: with the general loop there instead (the same speed, -1 to +3 %
                # alternating) every version compiled that loop too, 1.7 s on first use.
                if gathered:
                    if fbc == 26 and fb == 26:
                        _gathered_fb26(im, W, n, buf, P1, soft, ahead, acc[m])
                    elif fbc == 25 and fb == 25:
                        _gathered_fb25(im, W, n, buf, P1, soft, ahead, acc[m])
                    elif fbc == 24 and fb == 24:
                        _gathered_fb24(im, W, n, buf, P1, soft, ahead, acc[m])
                    elif fbc == 0:
                        _gathered_any(im, W, n, buf, P1, soft, ahead, fb, acc[m])
                    else:
                        _not_this_width(fb)
                elif fbc == 26 and fb == 26:
                    _vote_chunk_fb26(im, W, n, buf, soft, ahead, acc[m])
                elif fbc == 25 and fb == 25:
                    _vote_chunk_fb25(im, W, n, buf, soft, ahead, acc[m])
                elif fbc == 24 and fb == 24:
                    _vote_chunk_fb24(im, W, n, buf, soft, ahead, acc[m])
                elif fbc == 0:
                    _vote_chunk_any(im, W, n, buf, soft, ahead, fb, acc[m])
                else:
                    _not_this_width(fb)
    for m in range(M):
        _flush(acc[m], ny, fb, hist[m])


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _pdf_kernel(
    hist: NDArray[np.float64],  # (M, nx, ny) raw joint histograms (counts)
    wx: NDArray[np.float64],  # (2 rx + 1,) Gaussian weights along reflectivity, [1.0] = none
    wy: NDArray[np.float64],  # (2 ry + 1,) Gaussian weights along grey, [1.0] = none
    buf: NDArray[np.float64],  # (M, nx * ny + nx + ny) out: joint pdf, then its marginals
    tmp: NDArray[np.float64],  # (nx, ny) scratch
    mass: NDArray[np.float64],  # (M,) out: total of each raw histogram (its votes)
) -> None:
    """Smoothed (mass kept, zeros outside) and normalised pdfs of the histograms."""
    M, nx, ny = hist.shape
    rx = wx.shape[0] // 2
    ry = wy.shape[0] // 2
    nxy = nx * ny
    for m in range(M):
        h = hist[m]
        b = buf[m]
        mass[m] = _sum(h.reshape(nxy), 0, nxy)
        # Along reflectivity (rows) into tmp, then along grey into b. Every inner loop runs
        # over contiguous, independent cells of slices indexed from 0 (no serial
        # dependency, no negative-index handling), so it vectorises.
        for x in range(nx):
            dst = tmp[x]
            dst[:] = 0.0
            for k in range(max(-rx, -x), min(rx, nx - 1 - x) + 1):
                wk = wx[k + rx]
                src = h[x + k]
                for j in range(ny):
                    dst[j] += wk * src[j]
        b[:] = 0.0
        for x in range(nx):
            o = x * ny
            for k in range(-ry, ry + 1):
                wk = wy[k + ry]
                lo = max(0, -k)
                hi = min(ny, ny - k)
                dst = b[o + lo : o + hi]
                src = tmp[x, lo + k : hi + k]
                for j in range(hi - lo):
                    dst[j] += wk * src[j]
        # Row sums are the reflectivity marginal; rows added together the grey one.
        for x in range(nx):
            o = x * ny
            b[nxy + x] = _sum(b, o, o + ny)
            for j in range(ny):
                b[nxy + nx + j] += b[o + j]
        got = _sum(b, nxy, nxy + nx)
        inv = 1.0 / got if got > 0 else 1.0
        for i in range(nxy + nx + ny):
            b[i] *= inv


@numba.njit(cache=True, nogil=True, boundscheck=False, inline="always")
def _sum(a: NDArray[np.float64], lo: int, hi: int) -> float:
    """Sum of a[lo:hi] with four independent partial sums (no serial add chain)."""
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    s3 = 0.0
    i = lo
    while i + 4 <= hi:
        s0 += a[i]
        s1 += a[i + 1]
        s2 += a[i + 2]
        s3 += a[i + 3]
        i += 4
    while i < hi:
        s0 += a[i]
        i += 1
    return (s0 + s1) + (s2 + s3)


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _score_kernel(
    buf: NDArray[np.float64],  # (M, nx * ny + nx + ny) pdfs and marginals (_pdf_kernel)
    logs: NDArray[np.float64],  # same shape: their logarithms (any value where 0)
    nx: int,
    code: int,
    out: NDArray[np.float64],  # (M,) scores
) -> None:
    M = buf.shape[0]
    ny = (buf.shape[1] - nx) // (nx + 1)
    for m in range(M):
        b = buf[m]
        if code == 1:
            c2 = 0.0
            for x in range(nx):
                px = b[nx * ny + x]
                for j in range(ny):
                    q = px * b[nx * ny + nx + j]
                    if q > 0:
                        d = b[x * ny + j] - q
                        c2 += d * d / q
            out[m] = c2
            continue
        lg = logs[m]
        hxy = -_plogp_sum(b, lg, 0, nx * ny)
        hx = -_plogp_sum(b, lg, nx * ny, nx * ny + nx)
        hy = -_plogp_sum(b, lg, nx * ny + nx, b.shape[0])
        mi = hx + hy - hxy
        out[m] = mi if code == 0 else 1.0 - ((hxy - mi) / hxy if hxy > 0 else 1.0)


@numba.njit(cache=True, nogil=True, boundscheck=False, inline="always")
def _plogp_sum(p: NDArray[np.float64], lg: NDArray[np.float64], lo: int, hi: int) -> float:
    """Sum of p * log(p) over p[lo:hi] > 0 (four partial sums, branch-free selects)."""
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    s3 = 0.0
    i = lo
    while i + 4 <= hi:
        s0 += p[i] * lg[i] if p[i] > 0 else 0.0
        s1 += p[i + 1] * lg[i + 1] if p[i + 1] > 0 else 0.0
        s2 += p[i + 2] * lg[i + 2] if p[i + 2] > 0 else 0.0
        s3 += p[i + 3] * lg[i + 3] if p[i + 3] > 0 else 0.0
        i += 4
    while i < hi:
        s0 += p[i] * lg[i] if p[i] > 0 else 0.0
        i += 1
    return (s0 + s1) + (s2 + s3)


def statistic_kernel(
    hist: NDArray[np.float64],
    wx: NDArray[np.float64],
    wy: NDArray[np.float64],
    code: int,
    out: NDArray[np.float64],
    mass: NDArray[np.float64] | None = None,
) -> None:
    """Smooth each (M, nx, ny) histogram (mass kept) and score it into ``out`` (M,).

    ``mass`` (M,), when given, receives each raw histogram's total (its number of votes),
    summed while the histogram is in cache (a separate numpy sum of the freshly written
    histograms cost about 3 % of a full evaluation at 10^5 points).

    ``wx``, ``wy``: the Gaussian weights along reflectivity and grey ([1.0] = none);
    ``code``: :data:`STATISTIC_CODES` (MI, chi-square, 1 - NID). The same definitions as
    :mod:`camlidar.costs.statistics` (``smooth_histogram`` with these weights, then
    ``score``), in two compiled passes around numpy's vectorised logarithm instead of a
    dozen numpy passes; it agrees with them to rounding (other summation order).
    """
    M, nx, ny = hist.shape
    buf = np.empty((M, nx * ny + nx + ny))
    _pdf_kernel(hist, wx, wy, buf, np.empty((nx, ny)), np.empty(M) if mass is None else mass)
    if code == 1:
        logs = buf
    else:
        logs = np.maximum(buf, 1e-300)  # p * log(p) is only summed where p > 0
        np.log(logs, out=logs)
    _score_kernel(buf, logs, nx, code, out)


@numba.njit(cache=True, nogil=True, boundscheck=False, error_model="numpy", inline="always")
def _edge_project_chunk(X: NDArray[np.float32], Y: NDArray[np.float32],
                        Z: NDArray[np.float32], w: NDArray[np.float32],
                        Tk: NDArray[np.float32], fx: np.float32, fy: np.float32,
                        cx: np.float32, cy: np.float32, W: int, umax: np.float32,
                        vmax: np.float32, Q: NDArray[np.int32], A: NDArray[np.float32],
                        B: NDArray[np.float32], OK: NDArray[np.bool_]) -> None:
    """Stage 1 of :func:`edge_kernel` for a chunk's points (slices, so the loop index
    starts at 0): each point's top-left bilinear pixel ``Q`` = v0 W + u0 and weights
    ``A`` = u - u0, ``B`` = v - v0 (u0, v0 the truncated pixel), and whether it counts
    (``OK``: weighted, in front of the camera, inside the image; else pixel 0).
    Branch-free over coordinate rows, so that it vectorises; for the points that count,
    the same arithmetic as one point at a time (no fast-math: a NaN candidate counts
    nowhere)."""
    r00, r01, r02, t0 = Tk[0, 0], Tk[0, 1], Tk[0, 2], Tk[0, 3]
    r10, r11, r12, t1 = Tk[1, 0], Tk[1, 1], Tk[1, 2], Tk[1, 3]
    r20, r21, r22, t2 = Tk[2, 0], Tk[2, 1], Tk[2, 2], Tk[2, 3]
    zero = np.float32(0.0)
    one = np.float32(1.0)
    w32 = np.int32(W)
    for r in range(X.shape[0]):
        px = X[r]
        py = Y[r]
        pz = Z[r]
        z = r20 * px + r21 * py + r22 * pz + t2
        x = r00 * px + r01 * py + r02 * pz + t0
        y = r10 * px + r11 * py + r12 * pz + t1
        iz = one / (z if z > ZMIN else ZMIN)  # equals 1 / z for every point that counts
        u = fx * (x * iz) + cx
        v = fy * (y * iz) + cy
        ok = (w[r] != zero) & (z > ZMIN) & (u >= zero) & (u < umax) & (v >= zero) & (v < vmax)
        uo = u if ok else zero  # in [0, W - 1): a safe conversion, pixel 0 when not ok
        vo = v if ok else zero
        u0 = np.int32(uo)
        v0 = np.int32(vo)
        A[r] = uo - np.float32(u0)
        B[r] = vo - np.float32(v0)
        Q[r] = v0 * w32 + u0
        OK[r] = ok


@numba.njit(cache=True, nogil=True, boundscheck=False, inline="always")
def _edge_sample_chunk(im: NDArray[np.float32], W: int, n: int, w: NDArray[np.float32],
                       Q: NDArray[np.int32], A: NDArray[np.float32], B: NDArray[np.float32],
                       OK: NDArray[np.bool_], P: NDArray[np.float32],
                       G: NDArray[np.float32], Wt: NDArray[np.float32]) -> None:
    """Stage 2: the four bilinear neighbours of 16 points at a time (vector gathers into
    the rows of ``P``), then each point's weighted sample ``G`` and weight ``Wt``
    (vectorised; 0 where the point does not count): ``w (g0 + B (g1 - g0))`` with ``g0 =
    p00 + A (p01 - p00)`` and ``g1`` the same on the row below."""
    _wide_vectors()
    n16 = (n + 15) & ~15
    for r in range(n, n16):
        Q[r] = 0  # the last block's spare lanes read pixels 0, 1, W and W + 1
    P00 = P[0]
    P01 = P[1]
    P10 = P[2]
    P11 = P[3]
    for r in range(0, n16, 16):
        _gather_floats(im, Q, r, 0, P00)
        _gather_floats(im, Q, r, 1, P01)
        _gather_floats(im, Q, r, W, P10)
        _gather_floats(im, Q, r, W + 1, P11)
    zero = np.float32(0.0)
    for r in range(n):
        a = A[r]
        g0 = P00[r] + a * (P01[r] - P00[r])
        g1 = P10[r] + a * (P11[r] - P10[r])
        g = w[r] * (g0 + B[r] * (g1 - g0))
        G[r] = g if OK[r] else zero
        Wt[r] = w[r] if OK[r] else zero


@numba.njit(cache=True, nogil=True, boundscheck=False)
def edge_kernel(
    P3: NDArray[np.float32],  # (3, N) lidar points, all pairs concatenated, by coordinate
    w: NDArray[np.float32],  # (N,) range-discontinuity weight of each point
    starts: NDArray[np.int64],
    T: NDArray[np.float32],  # (M, n_pairs, 3, 4)
    intr: NDArray[np.float32],
    img: NDArray[np.float32],  # flat edge images
    img_off: NDArray[np.int64],
    img_wh: NDArray[np.int64],
    out: NDArray[np.float64],  # (M, 2): sum of w * edge, sum of w over projected points
) -> None:
    """Accumulate the edge-alignment sums of every candidate into ``out``.

    In stages a chunk of points and candidate, as in the histogram kernel: the projection
    (:func:`_edge_project_chunk`) and the samples (:func:`_edge_sample_chunk`, through
    vector gathers) vectorised, then the sums. Each candidate's sums add its points in the
    order pairs, then points (one point at a time, a float64 sum), so they are the same
    bits as one loop over the points with that float32 sample gives. Images of at least
    2 x 2 pixels.
    """
    M = T.shape[0]
    n_pairs = starts.shape[0] - 1
    Q = np.zeros(_CHUNK + 16, dtype=np.int32)
    A = np.empty(_CHUNK, dtype=np.float32)
    B = np.empty(_CHUNK, dtype=np.float32)
    OK = np.empty(_CHUNK, dtype=np.bool_)
    Pix = np.empty((4, _CHUNK + 16), dtype=np.float32)
    G = np.empty(_CHUNK, dtype=np.float32)
    Wt = np.empty(_CHUNK, dtype=np.float32)
    X = P3[0]
    Y = P3[1]
    Z = P3[2]
    for k in range(n_pairs):
        fx = intr[k, 0]
        fy = intr[k, 1]
        cx = intr[k, 2]
        cy = intr[k, 3]
        W = img_wh[k, 0]
        H = img_wh[k, 1]
        umax = np.float32(W - 1)
        vmax = np.float32(H - 1)
        im = img[img_off[k] : img_off[k] + W * H]
        for c0 in range(starts[k], starts[k + 1], _CHUNK):
            c1 = min(c0 + _CHUNK, starts[k + 1])
            n = c1 - c0
            for m in range(M):
                _edge_project_chunk(X[c0:c1], Y[c0:c1], Z[c0:c1], w[c0:c1], T[m, k],
                                    fx, fy, cx, cy, W, umax, vmax, Q, A, B, OK)
                _edge_sample_chunk(im, W, n, w[c0:c1], Q, A, B, OK, Pix, G, Wt)
                s = out[m, 0]
                t = out[m, 1]
                for r in range(n):  # in order, one at a time: the same float64 sums
                    s += G[r]
                    t += Wt[r]
                out[m, 0] = s
                out[m, 1] = t
