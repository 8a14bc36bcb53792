"""Eight float64 lanes at a time, for the compiled metrics (tiltlog.metrics.compiled): what LLVM
does not vectorise from numba's loops by itself, written as LLVM IR (numba intrinsics).

numpy's pairwise sum keeps eight accumulators, lane j summing the values 8m + j of a block: one
8-wide vector is exactly that, added in the same order, so a block's sum is numpy's to the last
bit (no reassociation, no fused multiply-add: the IR carries no fast-math flags). The other
operations gather, count and compare eight values at once; numba's own loops over them stay
scalar (8 scalar adds per group, a branch per kept value). On a CPU without 512-bit vectors LLVM
splits the same IR into narrower instructions: slower, but the same numbers.

Every function here reads ``src[at:at + 8]`` (or a block of ``size`` values from ``start``):
the caller keeps those indices inside the array.
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

LANES = 8
_DOUBLE = ir.DoubleType()
_VEC = ir.VectorType(_DOUBLE, LANES)
_I64 = ir.IntType(64)
_I64VEC = ir.VectorType(_I64, LANES)
_MASK = ir.VectorType(ir.IntType(1), LANES)


def _data(context, builder, ty, value):
    return context.make_array(ty)(context, builder, value).data


def _load(builder, pointer, at):
    """src[at:at + 8] as a vector (unaligned)."""
    return builder.load(builder.bitcast(builder.gep(pointer, [at]), _VEC.as_pointer()), align=8)


def _splat(builder, value, vector_type=_VEC):
    undef = ir.Constant(vector_type, ir.Undefined)
    one = builder.insert_element(undef, value, ir.Constant(ir.IntType(32), 0))
    zeros = ir.Constant(ir.VectorType(ir.IntType(32), LANES), [0] * LANES)
    return builder.shuffle_vector(one, undef, zeros)


def _count(builder, mask):
    """How many lanes of a mask are set, as int64."""
    bits = builder.bitcast(mask, ir.IntType(LANES))
    ctpop = cgutils.get_or_insert_function(
        builder.module, ir.FunctionType(ir.IntType(LANES), [ir.IntType(LANES)]), "llvm.ctpop.i8"
    )
    return builder.zext(builder.call(ctpop, [bits]), _I64)


def _compress_store(builder, vector, pointer, mask):
    """The lanes of ``vector`` that ``mask`` selects, in order, stored from ``pointer`` on (one
    vcompresspd with AVX-512; LLVM expands it elsewhere)."""
    suffix = "v8f64" if vector.type == _VEC else "v8i64"
    function = cgutils.get_or_insert_function(
        builder.module,
        ir.FunctionType(ir.VoidType(), [vector.type, pointer.type, _MASK]),
        "llvm.masked.compressstore." + suffix,
    )
    builder.call(function, [vector, pointer, mask])


def _inside(builder, x, low, high):
    return builder.and_(
        builder.fcmp_ordered(">=", x, _splat(builder, low)),
        builder.fcmp_ordered("<=", x, _splat(builder, high)),
    )


def _square_deviation(builder, x, centre):
    d = builder.fsub(x, centre)
    return builder.fmul(d, d)


def _block_sum(context, builder, signature, args, squares: bool):
    src, start, size = args[0], args[1], args[2]
    centre_scalar = args[3] if squares else None
    data = _data(context, builder, signature.args[0], src)
    centre = _splat(builder, centre_scalar) if squares else None

    def term(x):
        return _square_deviation(builder, x, centre) if squares else x

    groups = builder.sdiv(size, ir.Constant(_I64, LANES))
    acc = cgutils.alloca_once(builder, _VEC)
    builder.store(term(_load(builder, data, start)), acc)
    with cgutils.for_range(builder, builder.sub(groups, ir.Constant(_I64, 1))) as loop:
        at = builder.add(start, builder.mul(builder.add(loop.index, ir.Constant(_I64, 1)),
                                            ir.Constant(_I64, LANES)))  # fmt: skip
        builder.store(builder.fadd(builder.load(acc), term(_load(builder, data, at))), acc)
    lanes = builder.load(acc)
    r = [builder.extract_element(lanes, ir.Constant(ir.IntType(32), j)) for j in range(LANES)]
    pairs = [builder.fadd(r[2 * j], r[2 * j + 1]) for j in range(4)]
    res = cgutils.alloca_once(builder, _DOUBLE)
    builder.store(builder.fadd(builder.fadd(pairs[0], pairs[1]),
                               builder.fadd(pairs[2], pairs[3])), res)  # fmt: skip
    done = builder.mul(groups, ir.Constant(_I64, LANES))
    with cgutils.for_range(builder, builder.sub(size, done)) as loop:
        at = builder.add(start, builder.add(done, loop.index))
        x = builder.load(builder.gep(data, [at]))
        value = builder.fmul(builder.fsub(x, centre_scalar), builder.fsub(x, centre_scalar)) \
            if squares else x  # fmt: skip
        builder.store(builder.fadd(builder.load(res), value), res)
    return builder.load(res)


@intrinsic
def block_sum(typingctx, src, start, size):
    """numpy's pairwise-sum block of src[start:start + size], 8 ≤ size: eight accumulators,
    ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7)), then the last size % 8 one by one."""
    sig = types.float64(src, types.int64, types.int64)
    return sig, lambda c, b, s, a: _block_sum(c, b, s, a, squares=False)


@intrinsic
def block_square_sum(typingctx, src, start, size, centre):
    """block_sum of (x − centre)² over src[start:start + size], 8 ≤ size."""
    sig = types.float64(src, types.int64, types.int64, types.float64)
    return sig, lambda c, b, s, a: _block_sum(c, b, s, a, squares=True)


@intrinsic
def count_below(typingctx, src, at, bound):
    """How many of src[at:at + 8] are < bound."""
    sig = types.int64(src, types.int64, types.float64)

    def codegen(context, builder, signature, args):
        x = _load(builder, _data(context, builder, signature.args[0], args[0]), args[1])
        return _count(builder, builder.fcmp_ordered("<", x, _splat(builder, args[2])))

    return sig, codegen


@intrinsic
def keep_in_two(typingctx, src, at, low1, high1, low2, high2, dst, count):
    """The values of src[at:at + 8] inside [low1, high1] or [low2, high2] appended to
    dst[count:], in order; returns the new count."""
    sig = types.int64(src, types.int64, types.float64, types.float64, types.float64,
                      types.float64, dst, types.int64)  # fmt: skip

    def codegen(context, builder, signature, args):
        src_v, at_v, l1, h1, l2, h2, dst_v, count_v = args
        x = _load(builder, _data(context, builder, signature.args[0], src_v), at_v)
        mask = builder.or_(_inside(builder, x, l1, h1), _inside(builder, x, l2, h2))
        out = builder.gep(_data(context, builder, signature.args[6], dst_v), [count_v])
        _compress_store(builder, x, out, mask)
        return builder.add(count_v, _count(builder, mask))

    return sig, codegen


@intrinsic
def keep_outside(typingctx, src, at, low, high, dst, positions, count):
    """The values of src[at:at + 8] below ``low`` or above ``high`` appended to dst[count:]
    and their indices to positions[count:], in order; returns the new count."""
    sig = types.int64(src, types.int64, types.float64, types.float64, dst, positions,
                      types.int64)  # fmt: skip

    def codegen(context, builder, signature, args):
        src_v, at_v, low, high, dst_v, pos_v, count_v = args
        x = _load(builder, _data(context, builder, signature.args[0], src_v), at_v)
        mask = builder.or_(
            builder.fcmp_ordered("<", x, _splat(builder, low)),
            builder.fcmp_ordered(">", x, _splat(builder, high)),
        )
        out = builder.gep(_data(context, builder, signature.args[4], dst_v), [count_v])
        _compress_store(builder, x, out, mask)
        index = builder.add(_splat(builder, at_v, _I64VEC),
                            ir.Constant(_I64VEC, list(range(LANES))))  # fmt: skip
        where = builder.gep(_data(context, builder, signature.args[5], pos_v), [count_v])
        _compress_store(builder, index, where, mask)
        return builder.add(count_v, _count(builder, mask))

    return sig, codegen


@intrinsic
def count_unwrap_changes(typingctx, src, at):
    """How many of src[at:at + 8] (at ≥ 1) np.unwrap(period=360) would change or start a
    correction at: a step from the previous value of 180° or more (or NaN), or a zero (−0.0
    becomes +0.0)."""
    sig = types.int64(src, types.int64)

    def codegen(context, builder, signature, args):
        data = _data(context, builder, signature.args[0], args[0])
        x = _load(builder, data, args[1])
        before = _load(builder, data, builder.sub(args[1], ir.Constant(_I64, 1)))
        step = builder.fsub(x, before)
        fabs = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(_VEC, [_VEC]), "llvm.fabs.v8f64"
        )
        small = builder.fcmp_ordered("<", builder.call(fabs, [step]),
                                     _splat(builder, ir.Constant(_DOUBLE, 180.0)))  # fmt: skip
        zero = builder.fcmp_ordered("==", x, ir.Constant(_VEC, [0.0] * LANES))
        return _count(builder, builder.or_(builder.not_(small), zero))

    return sig, codegen


@intrinsic
def block_extremes(typingctx, src, start, size):
    """(min, max) of src[start:start + size], 8 ≤ size, without NaN: exact but for the sign
    of a zero (the caller settles a tie between zeros)."""
    sig = types.UniTuple(types.float64, 2)(src, types.int64, types.int64)

    def codegen(context, builder, signature, args):
        src_v, start, size = args
        data = _data(context, builder, signature.args[0], src_v)
        groups = builder.sdiv(size, ir.Constant(_I64, LANES))
        first = _load(builder, data, start)
        low, high = cgutils.alloca_once(builder, _VEC), cgutils.alloca_once(builder, _VEC)
        builder.store(first, low)
        builder.store(first, high)
        with cgutils.for_range(builder, builder.sub(groups, ir.Constant(_I64, 1))) as loop:
            at = builder.add(start, builder.mul(builder.add(loop.index, ir.Constant(_I64, 1)),
                                                ir.Constant(_I64, LANES)))  # fmt: skip
            x = _load(builder, data, at)
            lo, hi = builder.load(low), builder.load(high)
            builder.store(builder.select(builder.fcmp_ordered("<", x, lo), x, lo), low)
            builder.store(builder.select(builder.fcmp_ordered(">", x, hi), x, hi), high)
        lo_v, hi_v = builder.load(low), builder.load(high)
        lo_s = builder.extract_element(lo_v, ir.Constant(ir.IntType(32), 0))
        hi_s = builder.extract_element(hi_v, ir.Constant(ir.IntType(32), 0))
        lo_a, hi_a = cgutils.alloca_once(builder, _DOUBLE), cgutils.alloca_once(builder, _DOUBLE)
        builder.store(lo_s, lo_a)
        builder.store(hi_s, hi_a)
        for j in range(1, LANES):
            lj = builder.extract_element(lo_v, ir.Constant(ir.IntType(32), j))
            hj = builder.extract_element(hi_v, ir.Constant(ir.IntType(32), j))
            cur_l, cur_h = builder.load(lo_a), builder.load(hi_a)
            builder.store(builder.select(builder.fcmp_ordered("<", lj, cur_l), lj, cur_l), lo_a)
            builder.store(builder.select(builder.fcmp_ordered(">", hj, cur_h), hj, cur_h), hi_a)
        done = builder.mul(groups, ir.Constant(_I64, LANES))
        with cgutils.for_range(builder, builder.sub(size, done)) as loop:
            x = builder.load(builder.gep(data, [builder.add(start, builder.add(done, loop.index))]))
            cur_l, cur_h = builder.load(lo_a), builder.load(hi_a)
            builder.store(builder.select(builder.fcmp_ordered("<", x, cur_l), x, cur_l), lo_a)
            builder.store(builder.select(builder.fcmp_ordered(">", x, cur_h), x, cur_h), hi_a)
        return context.make_tuple(builder, signature.return_type,
                                  [builder.load(lo_a), builder.load(hi_a)])  # fmt: skip

    return sig, codegen


@intrinsic
def scan_block(typingctx, src, start, size, bounds, kept1, count1, kept3, count3, far, far_at,
               far_count, check):  # fmt: skip
    """One block of a long summary's first pass, each value loaded once: (block_sum, how many
    are < bounds[0], how many < bounds[2], the three new counts, unwrap changes) of
    src[start:start + size], 8 ≤ size. The values inside [bounds[0], bounds[1]] are appended
    to kept1[count1:], those inside [bounds[2], bounds[3]] to kept3[count3:], and those below
    bounds[4] or above bounds[5] to far[far_count:], their indices to far_at[far_count:]; each
    needs size free slots. The counts and the kept values cover the first size - size % 8
    values only (the caller does the rest); the unwrap changes (count_unwrap_changes) are
    counted only when ``check`` and start ≥ 1."""
    result = types.Tuple([types.float64] + [types.int64] * 6)
    sig = result(src, types.int64, types.int64, bounds, kept1, types.int64, kept3, types.int64,
                 far, far_at, types.int64, types.boolean)  # fmt: skip

    def codegen(context, builder, signature, args):
        (src_v, start, size, bounds_v, kept1_v, count1_v, kept3_v, count3_v, far_v, far_at_v,
         far_n, check_v) = args  # fmt: skip
        arg = signature.args
        data = _data(context, builder, arg[0], src_v)
        b = _data(context, builder, arg[3], bounds_v)
        low1, high1, low3, high3, below, above = (
            _splat(builder, builder.load(builder.gep(b, [ir.Constant(_I64, j)]))) for j in range(6)
        )
        kept1_p, kept3_p = (
            _data(context, builder, arg[4], kept1_v),
            _data(context, builder, arg[6], kept3_v),
        )
        far_p, far_at_p = (
            _data(context, builder, arg[8], far_v),
            _data(context, builder, arg[9], far_at_v),
        )
        acc = cgutils.alloca_once(builder, _VEC)
        counters = [cgutils.alloca_once_value(builder, v) for v in
                    (ir.Constant(_I64, 0), ir.Constant(_I64, 0), count1_v, count3_v, far_n,
                     ir.Constant(_I64, 0))]  # fmt: skip
        n1, n3, c1, c3, cf, bad = counters
        groups = builder.sdiv(size, ir.Constant(_I64, LANES))
        unwrapping = builder.and_(check_v, builder.icmp_signed(">=", start, ir.Constant(_I64, 1)))
        limit = _splat(builder, ir.Constant(_DOUBLE, 180.0))
        fabs = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(_VEC, [_VEC]), "llvm.fabs.v8f64"
        )
        lane_index = ir.Constant(_I64VEC, list(range(LANES)))

        def bump(slot, mask):
            builder.store(builder.add(builder.load(slot), _count(builder, mask)), slot)

        def append(vector, pointer, slot, mask):
            _compress_store(builder, vector, builder.gep(pointer, [builder.load(slot)]), mask)

        with cgutils.for_range(builder, groups) as loop:
            at = builder.add(start, builder.mul(loop.index, ir.Constant(_I64, LANES)))
            x = _load(builder, data, at)
            # the sum: lane j of the first group starts accumulator j, as numpy's r[j]
            first = builder.icmp_signed("==", loop.index, ir.Constant(_I64, 0))
            builder.store(builder.select(first, x, builder.fadd(builder.load(acc), x)), acc)
            under1 = builder.fcmp_ordered("<", x, low1)
            under3 = builder.fcmp_ordered("<", x, low3)
            in1 = builder.and_(builder.fcmp_ordered("<=", x, high1), builder.not_(under1))
            in3 = builder.and_(builder.fcmp_ordered("<=", x, high3), builder.not_(under3))
            bump(n1, under1)
            bump(n3, under3)
            append(x, kept1_p, c1, in1)
            bump(c1, in1)
            append(x, kept3_p, c3, in3)
            bump(c3, in3)
            outside = builder.or_(builder.fcmp_ordered("<", x, below),
                                  builder.fcmp_ordered(">", x, above))  # fmt: skip
            append(x, far_p, cf, outside)
            append(builder.add(_splat(builder, at, _I64VEC), lane_index), far_at_p, cf, outside)
            bump(cf, outside)
            with builder.if_then(unwrapping):
                before = _load(builder, data, builder.sub(at, ir.Constant(_I64, 1)))
                small = builder.fcmp_ordered("<", builder.call(fabs, [builder.fsub(x, before)]),
                                             limit)  # fmt: skip
                zero = builder.fcmp_ordered("==", x, ir.Constant(_VEC, [0.0] * LANES))
                bump(bad, builder.or_(builder.not_(small), zero))
        lanes = builder.load(acc)
        r = [builder.extract_element(lanes, ir.Constant(ir.IntType(32), j)) for j in range(LANES)]
        pairs = [builder.fadd(r[2 * j], r[2 * j + 1]) for j in range(4)]
        res = cgutils.alloca_once(builder, _DOUBLE)
        builder.store(builder.fadd(builder.fadd(pairs[0], pairs[1]),
                                   builder.fadd(pairs[2], pairs[3])), res)  # fmt: skip
        done = builder.mul(groups, ir.Constant(_I64, LANES))
        with cgutils.for_range(builder, builder.sub(size, done)) as loop:
            x = builder.load(builder.gep(data, [builder.add(start, builder.add(done, loop.index))]))
            builder.store(builder.fadd(builder.load(res), x), res)
        return context.make_tuple(
            builder,
            signature.return_type,
            [builder.load(res)] + [builder.load(c) for c in counters],
        )

    return sig, codegen
