"""C source of the compiled chunk: the inner step in a C loop, the bus's delay line a ring buffer.

:func:`da3c_opt.symbolic.team_step.build_chunk` specifies the chunk as a CasADi ``mapaccum`` of
the inner step (:func:`~da3c_opt.symbolic.team_step.build_inner`) gated by i < n_used, with the
delay line shifted as a block around it. Generated as C, that form spends most of its time
moving the state rather than computing: each step copies the whole state several times (the
``mapaccum`` levels keep every intermediate state, the gate selects between two full copies)
and, with a delayed bus, shifts the L − 1 other slots of the line (callgrind, one 100-step chunk:
E2 box 1.1 M instructions of which 35 % copies and gating; E2 on a 50-step delay line 4.2 M, of
which about 70 %).

:func:`chunk_source` emits the same function (same name, inputs, outputs and external C
interface, so :func:`casadi.external` loads it as it loaded the ``mapaccum`` one) as the
CasADi-generated C of the inner step plus a driver that

* runs the inner step n_used times (n_used clamped to [0, n]), ping-ponging two state buffers;
  the output columns of the steps i >= n_used are zeros (the ``mapaccum`` form computes them
  on the frozen state: both are "to be ignored");
* keeps the delay line of L slots (newest first in x) as a ring buffer R of L slots, R[m] =
  slot L − 1 − m on entry: step i delivers R[i mod L] (the slot published L steps earlier, on
  entry or by step i − L) and writes its fresh messages in its place; on exit slot j (published
  j + 1 steps ago) is R[(n_used − 1 − j) mod L]. Each step copies one slot in and one out.

The arithmetic of each step is the inner step's, so both forms give the same numbers
(``tests/test_step_cache.py`` compares them on random inputs).
"""

from __future__ import annotations

from typing import Any

from da3c_opt.symbolic import codegen

_DRIVER = """
/* da3c chunk driver: {name} = {n} steps of {inner} (da3c_opt/symbolic/chunk_driver.py) */
#define DA3C_N {n}
#define DA3C_NX {nx}
#define DA3C_NXS {nxs}
#define DA3C_NU {nu}
#define DA3C_NP {np}
#define DA3C_NY {ny}
#define DA3C_XO {xo}
#define DA3C_PER {per}
#define DA3C_L {lag}

static const casadi_int da3c_sp_x[3] = {{DA3C_NX, 1, 1}};
static const casadi_int da3c_sp_u[3] = {{DA3C_NU, DA3C_N, 1}};
static const casadi_int da3c_sp_p[3] = {{DA3C_NP, 1, 1}};
static const casadi_int da3c_sp_1[3] = {{1, 1, 1}};
static const casadi_int da3c_sp_y[3] = {{DA3C_NY, DA3C_N, 1}};

static void da3c_copy(const casadi_real* x, casadi_int n, casadi_real* y) {{
  casadi_int i;
  for (i = 0; i < n; ++i) y[i] = x[i];
}}

CASADI_SYMBOL_EXPORT int {name}_work(casadi_int* sz_arg, casadi_int* sz_res,
                                      casadi_int* sz_iw, casadi_int* sz_w) {{
  casadi_int a = 0, r = 0, iw = 0, w = 0;
  if ({inner}_work(&a, &r, &iw, &w)) return 1;
  if (sz_arg) *sz_arg = 4 + a;
  if (sz_res) *sz_res = 2 + r;
  if (sz_iw) *sz_iw = iw;
  if (sz_w) *sz_w = 2 * DA3C_NXS + DA3C_L * DA3C_PER + w;
  return 0;
}}

CASADI_SYMBOL_EXPORT int {name}_work_bytes(casadi_int* sz_arg, casadi_int* sz_res,
                                            casadi_int* sz_iw, casadi_int* sz_w) {{
  if ({name}_work(sz_arg, sz_res, sz_iw, sz_w)) return 1;
  if (sz_arg) *sz_arg *= sizeof(const casadi_real*);
  if (sz_res) *sz_res *= sizeof(casadi_real*);
  if (sz_iw) *sz_iw *= sizeof(casadi_int);
  if (sz_w) *sz_w *= sizeof(casadi_real);
  return 0;
}}

CASADI_SYMBOL_EXPORT int {name}(const casadi_real** arg, casadi_real** res, casadi_int* iw,
                                casadi_real* w, int mem) {{
  const casadi_real *x0 = arg[0], *U = arg[1], *p = arg[2];
  const casadi_real** a = arg + 4;
  casadi_real** r = res + 2;
  casadi_real *xa = w, *xb = w + DA3C_NXS, *ring = w + 2 * DA3C_NXS, *t;
  casadi_real* wi = ring + DA3C_L * DA3C_PER;
  casadi_real used = arg[3] ? arg[3][0] : 0.0;
  casadi_int i, j, m, n_used;
  if (!x0 || !U || !p) return 1;
  n_used = used >= DA3C_N ? DA3C_N : (used > 0.0 ? (casadi_int)used : 0);
  if ((casadi_real)n_used < used && n_used < DA3C_N) n_used += 1; /* i < used, as the gate */
  da3c_copy(x0, DA3C_XO, xa);
  da3c_copy(x0 + DA3C_XO + DA3C_L * DA3C_PER, DA3C_NX - DA3C_XO - DA3C_L * DA3C_PER,
            xa + DA3C_XO + DA3C_PER);
  for (m = 0; m < DA3C_L; ++m)
    da3c_copy(x0 + DA3C_XO + (DA3C_L - 1 - m) * DA3C_PER, DA3C_PER, ring + m * DA3C_PER);
  for (i = 0; i < n_used; ++i) {{
    casadi_real* slot = ring + (DA3C_L ? (i % (DA3C_L ? DA3C_L : 1)) : 0) * DA3C_PER;
    if (DA3C_L) da3c_copy(slot, DA3C_PER, xa + DA3C_XO);
    a[0] = xa;
    a[1] = U + i * DA3C_NU;
    a[2] = p;
    r[0] = xb;
    r[1] = res[1] ? res[1] + i * DA3C_NY : 0;
    if ({inner}(a, r, iw, wi, 0)) return 1;
    if (DA3C_L) da3c_copy(xb + DA3C_XO, DA3C_PER, slot);
    t = xa;
    xa = xb;
    xb = t;
  }}
  if (res[1])
    for (i = n_used * DA3C_NY; i < DA3C_N * DA3C_NY; ++i) res[1][i] = 0.0;
  if (res[0]) {{
    da3c_copy(xa, DA3C_XO, res[0]);
    da3c_copy(xa + DA3C_XO + DA3C_PER, DA3C_NX - DA3C_XO - DA3C_L * DA3C_PER,
              res[0] + DA3C_XO + DA3C_L * DA3C_PER);
    for (j = 0; j < DA3C_L; ++j) {{
      m = ((n_used - 1 - j) % (DA3C_L ? DA3C_L : 1) + DA3C_L) % (DA3C_L ? DA3C_L : 1);
      da3c_copy(ring + m * DA3C_PER, DA3C_PER, res[0] + DA3C_XO + j * DA3C_PER);
    }}
  }}
  return 0;
}}

CASADI_SYMBOL_EXPORT int {name}_checkout(void) {{ return 0; }}
CASADI_SYMBOL_EXPORT void {name}_release(int mem) {{ (void)mem; }}
CASADI_SYMBOL_EXPORT void {name}_incref(void) {{}}
CASADI_SYMBOL_EXPORT void {name}_decref(void) {{}}
CASADI_SYMBOL_EXPORT casadi_int {name}_n_in(void) {{ return 4; }}
CASADI_SYMBOL_EXPORT casadi_int {name}_n_out(void) {{ return 2; }}
CASADI_SYMBOL_EXPORT casadi_real {name}_default_in(casadi_int i) {{ (void)i; return 0; }}

CASADI_SYMBOL_EXPORT const char* {name}_name_in(casadi_int i) {{
  switch (i) {{
    case 0: return "x0";
    case 1: return "U";
    case 2: return "p";
    case 3: return "n_used";
    default: return 0;
  }}
}}

CASADI_SYMBOL_EXPORT const char* {name}_name_out(casadi_int i) {{
  switch (i) {{
    case 0: return "x_n";
    case 1: return "Y";
    default: return 0;
  }}
}}

CASADI_SYMBOL_EXPORT const casadi_int* {name}_sparsity_in(casadi_int i) {{
  switch (i) {{
    case 0: return da3c_sp_x;
    case 1: return da3c_sp_u;
    case 2: return da3c_sp_p;
    case 3: return da3c_sp_1;
    default: return 0;
  }}
}}

CASADI_SYMBOL_EXPORT const casadi_int* {name}_sparsity_out(casadi_int i) {{
  switch (i) {{
    case 0: return da3c_sp_x;
    case 1: return da3c_sp_y;
    default: return 0;
  }}
}}
"""


def chunk_source(layout: Any, n: int) -> tuple[str, str]:
    """(C source, function name) of the compiled chunk of ``layout`` with ``n`` steps (module
    docstring): the inner step generated by CasADi, then the driver.

    Raises:
        InvalidInputError: ``n`` is not a positive number of steps.
    """
    from da3c_opt.errors import InvalidInputError
    from da3c_opt.symbolic.bus_step import bus_view_size
    from da3c_opt.symbolic.team_step import build_inner, chunk_name

    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InvalidInputError("n", "a positive number of steps per chunk", n)
    name = chunk_name(layout, n)
    inner = build_inner(layout, name + "_inner")
    source = codegen.generate_source([inner], inner.name())
    driver = _DRIVER.format(
        name=name,
        inner=inner.name(),
        n=n,
        nx=layout.n_state,
        nxs=layout.step_state,
        nu=layout.n_input,
        np=layout.n_param,
        ny=layout.n_out,
        xo=layout.line_offset,
        per=bus_view_size(layout),
        lag=layout.bus_lag,
    )
    return source + driver, name


__all__ = ["chunk_source"]
