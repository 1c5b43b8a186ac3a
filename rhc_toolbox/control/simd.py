"""C for W particles at once from a CasADi SX Function of ``(z, p)`` (issue 14).

CasADi's own code generation evaluates a Function for one particle per call, and two
thirds of that time goes to scalar ``sin``/``cos`` library calls. :func:`lane_source`
walks the same Function's instruction list (the expression graph the one symbolic
problem builds; nothing is written a second time) and emits a C function that
evaluates ``W`` particles in the lanes of GCC vector types, with the per-particle
decision vector ``z`` in the lanes and the shared parameters ``p`` broadcast:

- instructions whose operands depend only on ``p`` stay scalar and run once per block
  of ``W`` particles (e.g. the cosine of a desired heading), with the C library's
  functions, exactly as in CasADi's code;
- arithmetic runs in the lanes in CasADi's order of operations; compiled with
  ``-ffp-contract=off`` it is bit-identical to the scalar code;
- ``sin``/``cos`` of lane values use :data:`TRIG`: Cody–Waite reduction by π/2 (three
  exact 33-bit parts and a tail) and Taylor kernels on |r| ≤ π/4, within 2 ulp of the
  C library (tested against numpy, also next to the zeros);
  lanes with |x| ≥ 1e5 are recomputed with the C library's functions.

Other math functions (``exp``, ``atan2``, …) run lane by lane through the C library,
bit for bit as in the scalar code. An operation outside :data:`LANE_OPS` raises
:class:`UnsupportedOperationError`, and callers keep the scalar code.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable

import casadi as ca
import numpy as np
import numpy.typing as npt

from rhc_toolbox.control.cbuffers import c_array, check_status
from rhc_toolbox.control.codegen import compile_library

__all__ = ["TRIG", "LaneFunction", "UnsupportedOperationError", "lane_source", "lane_width"]

FloatArray = npt.NDArray[np.float64]

_BINARY = {ca.OP_ADD: "+", ca.OP_SUB: "-", ca.OP_MUL: "*", ca.OP_DIV: "/"}
_COMPARE = {ca.OP_LT: "<", ca.OP_LE: "<=", ca.OP_EQ: "==", ca.OP_NE: "!="}
_LOGIC = {ca.OP_AND: "&&", ca.OP_OR: "||"}
_UNARY_LANE = {
    ca.OP_CEIL: "__builtin_ceil",
    ca.OP_FLOOR: "__builtin_floor",
    ca.OP_FABS: "__builtin_fabs",
    ca.OP_SQRT: "__builtin_sqrt",
}
_LIBM_UNARY = {
    ca.OP_EXP: "exp",
    ca.OP_LOG: "log",
    ca.OP_TAN: "tan",
    ca.OP_ASIN: "asin",
    ca.OP_ACOS: "acos",
    ca.OP_ATAN: "atan",
    ca.OP_SINH: "sinh",
    ca.OP_COSH: "cosh",
    ca.OP_TANH: "tanh",
}
_LIBM_BINARY = {ca.OP_ATAN2: "atan2", ca.OP_POW: "pow", ca.OP_FMOD: "fmod"}
_UNARY_SCALAR = {
    ca.OP_CEIL: "ceil",
    ca.OP_FLOOR: "floor",
    ca.OP_FABS: "fabs",
    ca.OP_SQRT: "sqrt",
    ca.OP_SIN: "sin",
    ca.OP_COS: "cos",
    **_LIBM_UNARY,
}
LANE_OPS = frozenset(
    {ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST, ca.OP_NEG, ca.OP_SQ, ca.OP_TWICE, ca.OP_SIN}
    | {ca.OP_COS, ca.OP_FMIN, ca.OP_FMAX, ca.OP_IF_ELSE_ZERO, ca.OP_ASSIGN, ca.OP_NOT}
    | set(_BINARY)
    | set(_LOGIC)
    | set(_LIBM_UNARY)
    | set(_LIBM_BINARY)
    | set(_COMPARE)
    | set(_UNARY_LANE)
)
"""CasADi operation codes :func:`lane_source` can emit."""


class UnsupportedOperationError(ValueError):
    """The Function uses an operation with no lane form (see :data:`LANE_OPS`)."""


def lane_width() -> int:
    """Particles per call of the emitted code: 8 doubles (one AVX-512 register; GCC
    splits the vector operations where the machine's registers are narrower)."""
    return 8


TRIG = r"""
/* sin and cos in the lanes: x = k pi/2 + r with pi/2 as three 33-bit parts (products
 * exact for |k| < 2^20) and a tail, Taylor polynomials on |r| <= pi/4, the quadrant from
 * the low bits of k. */
static inline void rhc_lane_sincos(rhc_vd x, rhc_vd* s_out, rhc_vd* c_out) {
  const rhc_vd shift = rhc_splat(0x1.8p52);
  rhc_vd t = x * 6.36619772367581382433e-01 + shift;
  rhc_vd k = t - shift;
  rhc_vl q = (rhc_vl)t;
  rhc_vd r = (((x - k * 1.57079632673412561417e+00) - k * 6.07710050630396597660e-11)
              - k * 2.02226624871116645580e-21) - k * 8.47842766036889956997e-32;
  rhc_vd r2 = r * r;
  rhc_vd s = rhc_splat(1.0 / 355687428096000.0);
  s = s * r2 - 1.0 / 1307674368000.0; s = s * r2 + 1.0 / 6227020800.0;
  s = s * r2 - 1.0 / 39916800.0; s = s * r2 + 1.0 / 362880.0;
  s = s * r2 - 1.0 / 5040.0; s = s * r2 + 1.0 / 120.0; s = s * r2 - 1.0 / 6.0;
  s = r + r * r2 * s;
  rhc_vd c = rhc_splat(-1.0 / 6402373705728000.0);
  c = c * r2 + 1.0 / 20922789888000.0; c = c * r2 - 1.0 / 87178291200.0;
  c = c * r2 + 1.0 / 479001600.0; c = c * r2 - 1.0 / 3628800.0;
  c = c * r2 + 1.0 / 40320.0; c = c * r2 - 1.0 / 720.0; c = c * r2 + 1.0 / 24.0;
  c = c * r2 - 0.5; c = 1.0 + r2 * c;
  rhc_vl odd = -(q & 1), sign_s = (q & 2) << 62, sign_c = ((q + 1) & 2) << 62;
  rhc_vl sv = (odd & (rhc_vl)c) | (~odd & (rhc_vl)s);
  rhc_vl cv = (odd & (rhc_vl)s) | (~odd & (rhc_vl)c);
  rhc_vd so = (rhc_vd)(sv ^ sign_s), co = (rhc_vd)(cv ^ sign_c);
  rhc_vd ax = (rhc_vd)((rhc_vl)x & 0x7fffffffffffffffLL);
  so = rhc_select(ax < 0x1p-27, x, so); /* sin x = x there, signed zeros kept */
  int l;
  for (l = 0; l < RHC_W; ++l) {
    if (!(__builtin_fabs(x[l]) < 1e5)) { /* large or not finite: the C library */
      so[l] = sin(x[l]);
      co[l] = cos(x[l]);
    }
  }
  *s_out = so;
  *c_out = co;
}
"""
"""The lanes' sincos; relies on ``rhc_vd``, ``rhc_vl``, ``rhc_splat`` and ``RHC_W``."""


def _header(width: int) -> str:
    return "\n".join(
        [
            "#include <math.h>",
            f"#define RHC_W {width}",
            f"typedef double rhc_vd __attribute__((vector_size({8 * width})));",
            f"typedef long long rhc_vl __attribute__((vector_size({8 * width})));",
            "static inline rhc_vd rhc_splat(double a) { return a - (rhc_vd){0}; }",
            "static inline rhc_vd rhc_select(rhc_vl m, rhc_vd a, rhc_vd b) {",
            "  return (rhc_vd)((m & (rhc_vl)a) | (~m & (rhc_vl)b));",
            "}",
            TRIG,
        ]
    )


class _Emitter:
    """SSA renaming of one Function's work vector into scalar and lane variables."""

    def __init__(self, function: ca.Function) -> None:
        self.function = function
        self.lines: list[str] = []
        self.slot: dict[int, tuple[str, bool]] = {}  # work slot -> (variable, is lane)
        self.count = 0
        self.trig: dict[str, tuple[str, str]] = {}  # lane variable -> (sin, cos)

    def fresh(self, lane: bool) -> str:
        self.count += 1
        return f"{'v' if lane else 's'}{self.count}"

    def define(self, out: int, expr: str, lane: bool) -> None:
        name = self.fresh(lane)
        self.lines.append(f"  {'rhc_vd' if lane else 'double'} {name} = {expr};")
        self.slot[out] = (name, lane)

    def lane_map(self, out: int, args: list[str], body: Callable[[list[str]], str]) -> None:
        """A lane value built element by element (GCC vectorises these short loops)."""
        name = self.fresh(True)
        elements = [f"{a}[l]" if a.startswith("v") else a for a in args]
        self.lines.append(f"  rhc_vd {name};")
        self.lines.append(f"  for (l = 0; l < RHC_W; ++l) {name}[l] = {body(elements)};")
        self.slot[out] = (name, True)

    def emit(self, k: int) -> None:
        f = self.function
        op = f.instruction_id(k)
        ins = f.instruction_input(k)
        out = f.instruction_output(k)
        if op not in LANE_OPS:
            op_names = {getattr(ca, n): n for n in dir(ca) if n.startswith("OP_")}
            raise UnsupportedOperationError(
                f"{f.name()}: operation {op_names.get(op, op)} has no lane form"
            )
        if op == ca.OP_CONST:
            self.define(out[0], repr(float(f.instruction_constant(k))), False)
            return
        if op == ca.OP_INPUT:
            i, nz = ins
            if i == 0:
                self.define(out[0], f"z{nz}", True)
            else:
                self.define(out[0], f"(arg{i} ? arg{i}[{nz}] : 0)", False)
            return
        if op == ca.OP_OUTPUT:
            name, lane = self.slot[ins[0]]
            value = name if lane else f"rhc_splat({name})"
            self.lines.append(f"  out{out[0]}_{out[1]} = {value};")
            return
        args = [self.slot[i] for i in ins]
        names = [a for a, _ in args]
        lane = any(is_lane for _, is_lane in args)
        x = names[0]
        if op in _BINARY:
            self.define(out[0], f"{x} {_BINARY[op]} {names[1]}", lane)
        elif op == ca.OP_ASSIGN:
            self.define(out[0], x, lane)
        elif op == ca.OP_NEG:
            self.define(out[0], f"-{x}", lane)
        elif op == ca.OP_SQ:
            self.define(out[0], f"{x} * {x}", lane)
        elif op == ca.OP_TWICE:
            self.define(out[0], f"{x} + {x}", lane)
        elif not lane:
            self.scalar(op, out[0], names)
        elif op in (ca.OP_SIN, ca.OP_COS):
            if x not in self.trig:
                s, c = self.fresh(True), self.fresh(True)
                self.lines.append(f"  rhc_vd {s}, {c};")
                self.lines.append(f"  rhc_lane_sincos({x}, &{s}, &{c});")
                self.trig[x] = (s, c)
            self.slot[out[0]] = (self.trig[x][op == ca.OP_COS], True)
        elif op in _UNARY_LANE:
            self.lane_map(out[0], names, lambda e: f"{_UNARY_LANE[op]}({e[0]})")
        elif op in _LIBM_UNARY:  # the C library's function, lane by lane
            self.lane_map(out[0], names, lambda e: f"{_LIBM_UNARY[op]}({e[0]})")
        elif op in _LIBM_BINARY:
            self.lane_map(out[0], names, lambda e: f"{_LIBM_BINARY[op]}({e[0]}, {e[1]})")
        elif op in _COMPARE:
            self.lane_map(out[0], names, lambda e: f"({e[0]} {_COMPARE[op]} {e[1]}) ? 1.0 : 0.0")
        elif op == ca.OP_NOT:
            self.lane_map(out[0], names, lambda e: f"!{e[0]} ? 1.0 : 0.0")
        elif op in _LOGIC:
            self.lane_map(out[0], names, lambda e: f"({e[0]} {_LOGIC[op]} {e[1]}) ? 1.0 : 0.0")
        elif op == ca.OP_IF_ELSE_ZERO:
            self.lane_map(out[0], names, lambda e: f"{e[0]} != 0 ? {e[1]} : 0.0")
        elif op == ca.OP_FMIN:  # C99 fmin: a NaN operand yields the other one
            self.lane_map(
                out[0], names, lambda e: f"({e[1]} < {e[0]} || {e[0]} != {e[0]}) ? {e[1]} : {e[0]}"
            )
        else:  # OP_FMAX
            self.lane_map(
                out[0], names, lambda e: f"({e[1]} > {e[0]} || {e[0]} != {e[0]}) ? {e[1]} : {e[0]}"
            )

    def scalar(self, op: int, out: int, names: list[str]) -> None:
        """An instruction on shared values only: once per block, as CasADi's C does it."""
        x = names[0]
        if op in _UNARY_SCALAR:
            self.define(out, f"{_UNARY_SCALAR[op]}({x})", False)
        elif op in _LIBM_BINARY:
            self.define(out, f"{_LIBM_BINARY[op]}({x}, {names[1]})", False)
        elif op in _COMPARE:
            self.define(out, f"({x} {_COMPARE[op]} {names[1]}) ? 1.0 : 0.0", False)
        elif op == ca.OP_NOT:
            self.define(out, f"!{x} ? 1.0 : 0.0", False)
        elif op in _LOGIC:
            self.define(out, f"({x} {_LOGIC[op]} {names[1]}) ? 1.0 : 0.0", False)
        elif op == ca.OP_IF_ELSE_ZERO:
            self.define(out, f"{x} != 0 ? {names[1]} : 0.0", False)
        else:
            self.define(out, f"{'fmin' if op == ca.OP_FMIN else 'fmax'}({x}, {names[1]})", False)


def lane_source(function: ca.Function, name: str, *, header: bool = True) -> str:
    """C source of ``name``: ``function`` of (z, p, …) for :func:`lane_width` particles
    per call.

    The emitted ``int name(const double* Z, int stride, const double* arg1, …,
    double* res0, …)`` reads particle ``l``'s ``z`` (``d`` = nnz of input 0 values) at
    ``Z + l·stride``, the shared inputs ``arg1…`` as CasADi's code does (NULL reads as
    zeros), and writes output ``i`` of particle ``l`` (its nonzeros, dense) to
    ``res_i + l·nnz_i``. It returns 0, or -1 (``RHC_BAD_D`` of
    :mod:`rhc_toolbox.control.cbuffers`) without reading anything when ``stride < d``
    (rows that overlap would read past a buffer of ``RHC_W·stride`` values).

    With ``header=False`` the shared declarations (vector types, the lanes' sincos) are
    left out, for a second lane function in the same file.

    Raises
    ------
    UnsupportedOperationError
        For an operation outside :data:`LANE_OPS`.
    ValueError
        If ``function`` is not an SX Function or an output is not dense.
    """
    if not function.is_a("SXFunction"):
        raise ValueError(f"{function.name()}: lane code needs an SX Function")
    for i in range(function.n_out()):
        if not function.sparsity_out(i).is_dense():
            raise ValueError(f"{function.name()}: output {i} is not dense")
    emitter = _Emitter(function)
    for k in range(function.n_instructions()):
        emitter.emit(k)
    n_in, n_out, d = function.n_in(), function.n_out(), function.nnz_in(0)
    params = ["const double* Z", "int stride"]
    params += [f"const double* arg{i}" for i in range(1, n_in)]
    params += [f"double* res{i}" for i in range(n_out)]
    body = [f"int {name}({', '.join(params)}) {{", "  int l;"]
    body.append(f"  if (stride < {d}) return -1; /* RHC_BAD_D: rows shorter than z */")
    body += [f"  rhc_vd z{j};" for j in range(d)]
    body.append("  for (l = 0; l < RHC_W; ++l) {")
    body += [f"    z{j}[l] = Z[(long)l * stride + {j}];" for j in range(d)]
    body.append("  }")
    sizes = [function.nnz_out(i) for i in range(n_out)]
    body += [
        f"  rhc_vd out{i}_{k} = rhc_splat(0.0);" for i in range(n_out) for k in range(sizes[i])
    ]
    body += emitter.lines
    for i in range(n_out):  # particle l's output i at res_i + l·nnz_i (row-major)
        for k in range(sizes[i]):
            body.append(
                f"  for (l = 0; l < RHC_W; ++l) res{i}[l * {sizes[i]} + {k}] = out{i}_{k}[l];"
            )
    body += ["  (void)l;", "  return 0;", "}"]
    return "\n".join([_header(lane_width()) if header else "", *body, ""])


class LaneFunction:
    """A compiled :func:`lane_source` of ``function``, callable from Python on any number
    of particles (the last block padded with copies of its first particle).

    Used by the tests and the bench; the swarm driver calls the lane code from C.
    Construction returns a usable object only with a working compiler: see
    :meth:`build`. Blocks are sized by the width compiled into the library (its
    ``<name>_width()``), never by a width assumed in Python.
    """

    def __init__(self, function: ca.Function, library: ctypes.CDLL, name: str) -> None:
        self.function = function
        width = getattr(library, f"{name}_width")
        width.argtypes, width.restype = [], ctypes.c_int
        self.width = int(width())
        if self.width < 1:
            raise ValueError(f"{name}: compiled lane width {self.width} < 1")
        self._call = getattr(library, name)
        self._call.restype = ctypes.c_int
        self._n_shared = function.n_in() - 1
        self._name = name

    @classmethod
    def build(cls, function: ca.Function) -> LaneFunction | None:
        """Compile the lane form of ``function``; None when no compiler works."""
        name = f"{function.name()}_lanes"
        source = lane_source(function, name) + f"int {name}_width(void) {{ return RHC_W; }}\n"
        library = compile_library([], f"rhc_lanes_{function.name()}", source)
        return None if library is None else cls(function, library.cdll, name)

    def __call__(self, Z: npt.ArrayLike, *shared: npt.ArrayLike) -> list[FloatArray]:
        """Outputs for particles ``Z`` (n × nnz of input 0): (n,) for a scalar output,
        (n, nnz) otherwise.

        ``Z`` and the shared inputs (input ``i`` as a flat vector of its nnz values) may
        be any array-likes of a dtype that casts safely to float64: they are copied into
        C-contiguous float64 buffers (:func:`~rhc_toolbox.control.cbuffers.c_array`).

        Raises
        ------
        ValueError
            For a wrong number of shared inputs, a wrong shape, or values that do not
            cast safely to float64.
        """
        f, where = self.function, f"LaneFunction({self.function.name()})"
        d = f.nnz_in(0)
        if len(shared) != self._n_shared:
            raise ValueError(f"{where}: expected {self._n_shared} shared inputs, got {len(shared)}")
        Z = c_array(where, "Z", Z, (None, d))
        args = [
            c_array(where, f"shared input {i + 1}", a, (f.nnz_in(i + 1),))
            for i, a in enumerate(shared)
        ]
        n, W = Z.shape[0], self.width
        blocks = -(-n // W)
        padded = np.empty((blocks * W, d))
        padded[:n] = Z
        for b in range(blocks):  # a short last block repeats its first particle
            padded[max(n, b * W) : (b + 1) * W] = Z[b * W] if b * W < n else 0.0
        sizes = [f.nnz_out(i) for i in range(f.n_out())]
        outs = [np.zeros((blocks * W, size)) for size in sizes]
        for b in range(blocks):
            pointers = [ctypes.c_void_p(padded[b * W :].ctypes.data), ctypes.c_int(d)]
            pointers += [ctypes.c_void_p(a.ctypes.data) for a in args]
            pointers += [ctypes.c_void_p(o[b * W :].ctypes.data) for o in outs]
            check_status(self._name, self._call(*pointers))
        return [o[:n, 0].copy() if o.shape[1] == 1 else o[:n].copy() for o in outs]
