"""``sphpetsc bench``: the time of every stage of a full solve, against a fixed baseline.

    mpiexec -n 2 python -m sphpetsc bench --particles 10000 100000 --summary bench.json
    mpiexec -n 2 python -m sphpetsc bench --time-to-accuracy --summary tta.json
    mpiexec -n 2 python -m sphpetsc bench --amg-tuning --particles 100000
    python -m sphpetsc bench --merge r1.json r2.json --summary all.json --table bench.md \\
        --plot bench_stages.png

Modes (one module each; this one is the command line)
------------------------------------------------------
bench (default, :mod:`.measure`)
    For each N of ``--particles``: generate N interior particles, assemble and solve with
    the scheme (``--scheme``, default the default preset), write the VTU/PVTU output, and
    report the time of every stage — ``particles`` (generation), ``partition``, ``halo``,
    ``neighbour search``, ``stencil``, ``assembly`` (PETSc MPIAIJ from CSR), ``pc setup``,
    ``solve`` (KSP), ``output`` — with iterations and the peak resident memory of every
    rank. Each stage is a PETSc log stage (``-log_view`` shows them); its time is the wall
    time between push and pop, the maximum over ranks. In the same run and on the same
    ranks a baseline is solved: GMRES + BoomerAMG on the 5-point Laplacian (the ``fd5``
    discretisation on a grid with about N unknowns, assembled once and solved
    ``--baseline-repeat`` times, the fastest counting, as the method's own system is;
    :func:`.measure.best_ksp` charges every run the conversion of A to hypre's matrix that
    only the first does) with the solver options of
    :data:`BASELINE_OPTIONS`, whatever the method's defaults or the command line's
    BoomerAMG options say. Every stage is also printed as a ratio to the baseline's KSP
    time (PC setup + solve), which makes numbers of this noisy machine comparable across
    runs.
``--time-to-accuracy`` (:mod:`.accuracy`)
    For the solution (u3) the smallest particle count at which each method of
    ``--schemes`` (default: every scheme preset, on ``--layout`` particles, P1 FEM on the
    same, FD5 on a grid) reaches δ ≤ ``--target-delta`` (1e-4): a first solve at
    ``--start``, jumps to the count that the error order predicts, then steps of at most
    15 % until the count passes and the one a step below fails. The wall time of a full
    solve (generation to solution, no output) at the count found is the best of the
    search's run and ``--repeat`` more. A method that does not get there by
    ``--max-particles`` is reported as not reached.
``--amg-tuning`` (:mod:`.amg`)
    Assembles the scheme's matrix once per N and solves it with every BoomerAMG option set
    of :data:`AMG_SETS` (or those named by ``--amg-sets``).
``--merge FILE …`` (:mod:`.report`)
    No solve: merges the JSON of earlier runs (e.g. one process per ranks × N, as
    ``scripts/bench`` does) into ``--summary``, a Markdown report (``--table``) and a
    log-log plot of time against N per stage (``--plot``).

The command line's solver options (``-ksp_*``, ``-pc_*``) reach every solve (the
baseline's BoomerAMG settings stay pinned). Which targets a run meets is for
``benchmarks/targets.py`` to say, not for this package.

Memory
------
The peak resident set of every rank is the kernel's high-water mark (VmHWM,
:mod:`sphpetsc.pipeline.memory`). Before each measured run the mark is reset, so the number of a run
is the peak of that run alone, even when several sizes share one process; where the reset
is refused, the numbers are cumulative over the process and the summary says so
(``rss_reset: false``).

Warm-up
-------
Before the measured runs a small untimed solve (2,000 particles, and the baseline) loads
the modules and hypre, so that the first size does not pay for imports (``--no-warmup``
turns it off).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any, Callable

from sphpetsc.api import METHODS
from sphpetsc.cli.options import (
    Parser,
    UsageError,
    add_list_arg,
    add_problem_args,
    make_method,
    nonneg_int,
    positive_float,
    positive_int,
    rank0_printer,
)
from sphpetsc.collective import collective_errors
from sphpetsc.io.files import write_json
from sphpetsc.studies.bench.accuracy import format_tta, grid_count, search_count, time_to_accuracy
from sphpetsc.studies.bench.amg import (
    AMG_DEFAULTS,
    AMG_SETS,
    amg_options,
    amg_section,
    amg_sweep,
    format_amg,
    format_amg_row,
    write_amg_section,
)
from sphpetsc.studies.bench.machine import load_average, machine_info, utc_now
from sphpetsc.studies.bench.measure import (
    BASELINE_OPTIONS,
    KSP_STAGES,
    PRESOLVE_STAGES,
    STAGES,
    bench_entry,
    format_entry,
    measure_baseline,
    measure_solve,
)
from sphpetsc.studies.bench.report import (
    load_results,
    markdown_report,
    merge_results,
    plot_stages,
    split_results,
)
from sphpetsc.studies.common import write_text

__all__ = [
    "AMG_DEFAULTS",
    "AMG_SETS",
    "BASELINE_OPTIONS",
    "KSP_STAGES",
    "PRESOLVE_STAGES",
    "STAGES",
    "amg_options",
    "bench_entry",
    "grid_count",
    "main",
    "markdown_report",
    "merge_results",
    "plot_stages",
    "search_count",
    "split_results",
    "time_to_accuracy",
]

_WARMUP_N = 2000


def _parser() -> Parser:
    p = Parser(
        prog="sphpetsc bench",
        description="Time every stage of a full solve on N interior particles, against "
                    "GMRES + BoomerAMG on a 5-point Laplacian of the same size; or the time "
                    "to reach an accuracy; or BoomerAMG option sets on the method's matrix. "
                    "Single-dash options (-log_view, -pc_hypre_boomeramg_...) go to PETSc.",
        epilog="Example: mpiexec -n 2 python -m sphpetsc bench --particles 10000 100000 "
               "--summary bench.json",
    )
    add_problem_args(p, particles_default=None)
    g = p.add_argument_group("bench")
    g.add_argument("--particles", type=positive_int, nargs="+", metavar="N",
                   default=[10_000, 100_000],
                   help="interior particle counts to time (10000 100000)")
    g.add_argument("--domain", metavar="SPEC", default=None,
                   help="where the particles are (the unit square); a 3D one (box:..., "
                        "ball:..., shell:...) solves the 3D analogue of --solution and "
                        "compares with FD7 on the unit cube's grid instead of FD5")
    g.add_argument("--no-baseline", action="store_true",
                   help="skip the FD5 baseline (ratios are then not printed)")
    g.add_argument("--baseline-repeat", type=positive_int, default=3, metavar="R",
                   help="PC setup + solve runs of the method and of the baseline, each on "
                        "its own matrix; the fastest counts, A's conversion to hypre in "
                        "every run (3)")
    g.add_argument("--output", metavar="DIR", default=None,
                   help="write the VTU output under this folder and keep it (default: a "
                        "temporary folder, removed after each size)")
    g.add_argument("--no-output", action="store_true",
                   help="write no VTU output (no 'output' stage)")
    g.add_argument("--no-warmup", action="store_true",
                   help="no untimed warm-up solve before the measured ones")
    g.add_argument("--summary", metavar="FILE", default=None, help="write the JSON here")
    g.add_argument("--quiet", action="store_true", help="print only the result tables")
    t = p.add_argument_group("time to accuracy")
    t.add_argument("--time-to-accuracy", action="store_true",
                   help="smallest count (steps ≤ 15%%) at which every method of --schemes "
                        "reaches the target (fd5 on a grid, the others on --layout "
                        "particles), and the wall time of a full solve there")
    add_list_arg(t, "--schemes", METHODS, "method", note=" to compare")
    t.add_argument("--target-delta", type=positive_float, default=1e-4, metavar="D",
                   help="target max-norm relative error δ (1e-4)")
    t.add_argument("--start", type=positive_int, default=10_000, metavar="N",
                   help="first particle count of the search (10000)")
    t.add_argument("--max-particles", type=positive_int, default=4_000_000, metavar="N",
                   help="give up above this count (4000000)")
    t.add_argument("--repeat", type=nonneg_int, default=1, metavar="R",
                   help="extra timed solves at the count found / per AMG set; the best "
                        "counts (1)")
    a = p.add_argument_group("AMG tuning")
    a.add_argument("--amg-tuning", action="store_true",
                   help="run every BoomerAMG option set on the scheme's matrix")
    a.add_argument("--amg-sets", nargs="+", metavar="NAME", choices=list(AMG_SETS),
                   default=None, help=f"sets to try (all): {', '.join(AMG_SETS)}")
    a.add_argument("--amg-pmat", choices=["A", *METHODS], default="A", metavar="METHOD",
                   help="build the preconditioner from this method's matrix on the same "
                        "particles (A: the scheme's own)")
    a.add_argument("--amg-doc", metavar="FILE", default=None,
                   help="write the results as a section of this Markdown page (e.g. "
                        "docs/results/amg_tuning/amg_tuning.md), replacing the section of "
                        "the same --amg-key")
    a.add_argument("--amg-key", metavar="KEY", default=None,
                   help="the section's key in --amg-doc (default: scheme-layout-pmat)")
    a.add_argument("--amg-title", metavar="TEXT", default=None,
                   help="the section's title in --amg-doc")
    q = p.add_argument_group("the peer (pycompadre GMLS)")
    q.add_argument("--peer", action="store_true",
                   help="pycompadre's GMLS Laplacians (SuperLU) beside --schemes on the same "
                        "particles, for --solutions at every --particles count")
    q.add_argument("--peer-degrees", type=positive_int, nargs="+", default=None,
                   metavar="D", help="GMLS degrees (3 5 6)")
    q.add_argument("--peer-python", metavar="PATH", default=None,
                   help="the peer environment's Python (default $SPHPETSC_PEER_PYTHON, "
                        "else .venv-peers/bin/python); 'quoted': do not run the peer, "
                        "put issue 9's quoted numbers beside ours")
    q.add_argument("--solutions", nargs="+", default=["u3", "u4"], metavar="U",
                   help="manufactured solutions of the peer comparison (u3 u4)")
    q.add_argument("--peer-doc", metavar="FILE", default=None,
                   help="write the comparison page here (e.g. docs/results/peer/peer.md)")
    q.add_argument("--peer-note", metavar="TEXT", default="",
                   help="a closing paragraph for --peer-doc (e.g. how the peer was built)")
    m = p.add_argument_group("reports (no solve)")
    m.add_argument("--merge", nargs="+", metavar="FILE", default=None,
                   help="merge bench/time-to-accuracy JSON files instead of solving")
    m.add_argument("--table", metavar="FILE", default=None,
                   help="also write the Markdown report here")
    m.add_argument("--plot", metavar="FILE", default=None,
                   help="also write a log-log PNG of time against N per stage")
    return p


def main(comm, argv: list[str], petsc_options: dict | None = None) -> None:
    """Run the benchmark with flags ``argv`` and the command line's solver options
    ``petsc_options`` (collective)."""
    args = _parser().parse_args(argv)
    modes = [args.merge is not None, args.time_to_accuracy, args.amg_tuning, args.peer]
    if sum(modes) > 1:
        raise UsageError("--merge, --time-to-accuracy, --amg-tuning and --peer exclude each "
                         "other")
    if args.domain is not None and any(modes):
        raise UsageError("--domain is for the bench mode (no --merge, --time-to-accuracy, "
                         "--amg-tuning or --peer)")
    if args.output and args.no_output:
        raise UsageError("--output and --no-output exclude each other")
    if args.output:
        out = Path(args.output)
        if out.exists() and not out.is_dir():
            raise UsageError(f"--output must be a folder, got the file {args.output!r}")
    say = rank0_printer(comm, args.quiet)
    if args.merge is not None:
        _on_rank0(comm, lambda: _merge(args))
    elif args.time_to_accuracy:
        _tta_mode(comm, args, say, petsc_options)
    elif args.amg_tuning:
        _amg_mode(comm, args, say, petsc_options, argv)
    elif args.peer:
        _peer_mode(comm, args, say, petsc_options, argv)
    else:
        _bench_mode(comm, args, say, petsc_options)


def _on_rank0(comm, fn: Callable[[], Any]) -> None:
    """Run ``fn`` on rank 0 only; if it fails, every rank raises (collective)."""
    with collective_errors(comm):
        if comm.Get_rank() == 0:
            fn()


def _write_reports(args, results: list[dict], tta) -> None:
    """``--table`` and ``--plot`` of ``results`` (call on one rank)."""
    if args.table:
        plot = os.path.relpath(args.plot, Path(args.table).resolve().parent) if args.plot else None
        write_text(args.table, markdown_report(results, tta, plot))
    if args.plot:
        plot_stages(results, args.plot)


def _method(args, name: str):
    """The discretisation ``name`` with the flags' scheme overrides."""
    return make_method(argparse.Namespace(**{**vars(args), "scheme": name}))


# --------------------------------------------------------------------------------------------
# the modes


def _domain(spec: str | None):
    """The domain of ``--domain`` (None: the unit square), a bad spec as a usage line."""
    if spec is None:
        return None
    from sphpetsc.geometry.specs import domain_from_spec

    try:
        return domain_from_spec(spec)
    except ValueError as exc:
        raise UsageError(f"--domain: {exc}") from None


def _bench_mode(comm, args, say, petsc_options) -> None:
    scheme = make_method(args)
    size = comm.Get_size()
    domain = _domain(args.domain)
    dim = int(getattr(domain, "dim", 2))
    run = {"solution": args.solution, "layout": args.layout, "seed": args.seed,
           "write_output": not args.no_output, "petsc_options": petsc_options}
    say(f"bench: {args.solution}, {args.layout} particles"
        + (f" in {domain!r}" if domain is not None else "")
        + f", scheme {scheme.name}, {size} rank(s), N = "
        + ", ".join(f"{n:,}" for n in args.particles))
    if not args.no_warmup:
        measure_solve(comm, _WARMUP_N, scheme, **run, domain=domain)
        if not args.no_baseline:
            measure_baseline(comm, _WARMUP_N, args.solution, 1, petsc_options, dim)
    results = []
    for n in args.particles:
        entry = bench_entry(comm, n, scheme, output_root=args.output,
                            baseline_repeat=0 if args.no_baseline else args.baseline_repeat,
                            domain=domain, **run)
        results.append(entry)
        if comm.Get_rank() == 0:
            print(format_entry(entry), flush=True)
        if args.summary:  # after every size, so that a later failure keeps the earlier ones
            _on_rank0(comm, lambda: write_json(args.summary, results))
    if args.table or args.plot:
        _on_rank0(comm, lambda: _write_reports(args, results, None))


def _tta_mode(comm, args, say, petsc_options) -> None:
    methods = [(name, _method(args, name), "grid" if name == "fd5" else args.layout)
               for name in args.schemes]
    say(f"bench: time to accuracy, {args.solution}, δ ≤ {args.target_delta:g}, "
        f"{comm.Get_size()} rank(s); {', '.join(n for n, _, lay in methods if lay != 'grid')}"
        f" on {args.layout} particles" + (", fd5 on a grid" if "fd5" in args.schemes else ""))
    summary = time_to_accuracy(comm, methods, args.solution, args.target_delta, args.start,
                               args.max_particles, args.repeat, args.seed, petsc_options,
                               warmup=0 if args.no_warmup else _WARMUP_N, log=say)
    if comm.Get_rank() == 0:
        print(format_tta(summary), flush=True)
    if args.summary:
        _on_rank0(comm, lambda: write_json(args.summary, summary))
    if args.table or args.plot:
        _on_rank0(comm, lambda: _write_reports(args, [], summary))


def _amg_mode(comm, args, say, petsc_options, argv: list[str]) -> None:
    scheme = make_method(args)
    names = args.amg_sets or list(AMG_SETS)
    pmat = None if args.amg_pmat == "A" else _method(args, args.amg_pmat)
    say(f"bench: AMG tuning on the {scheme.name} matrix"
        + (f" (preconditioner from {pmat.name})" if pmat else "")
        + f", {comm.Get_size()} rank(s), sets {', '.join(names)}")
    load0 = load_average()

    done: list[dict] = []

    def section() -> None:
        key = args.amg_key or f"{scheme.name}-{args.layout}-{args.amg_pmat}"
        title = args.amg_title or (f"{scheme.name}, {args.layout} particles, P = "
                                   f"{args.amg_pmat}, {comm.Get_size()} ranks")
        command = _command(comm, argv, petsc_options)
        load = f"{_fmt_load(load0)} at the start, {_fmt_load(load_average())} at the end"
        text = amg_section(done, title, command, load, names)
        _on_rank0(comm, lambda: write_amg_section(args.amg_doc, key, text))

    def show(rec: dict) -> None:
        if comm.Get_rank() == 0 and not args.quiet:
            print(format_amg_row(rec), flush=True)
        done.append(rec)
        if args.amg_doc and len(done) % len(names) == 0:  # after every N: kept if stopped
            section()

    rows = amg_sweep(comm, scheme, args.particles, names, args.solution, args.layout,
                     args.seed, args.repeat, petsc_options, on_row=show, preconditioner=pmat)
    if comm.Get_rank() == 0:
        print(format_amg(rows), flush=True)
    if args.summary:
        summary = {"amg_tuning": rows, "scheme": scheme.name, "machine": machine_info(),
                   "date": utc_now(), "load": load_average()}
        _on_rank0(comm, lambda: write_json(args.summary, summary))
    if args.table:
        _on_rank0(comm, lambda: write_text(args.table, format_amg(rows) + "\n"))


def _peer_mode(comm, args, say, petsc_options, argv: list[str]) -> None:
    from sphpetsc.problems.problem import get_problem
    from sphpetsc.studies.bench.peer import PEER_DEGREES, peer_python, peer_report, peer_study

    for u in args.solutions:
        if get_problem(u).exact is None:
            raise UsageError(f"--solutions: {u!r} has no exact solution to compare with")
    python = None  # --peer-python quoted: issue 9's numbers for the peer
    if args.peer_python != "quoted":
        try:
            python = peer_python(args.peer_python)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    # our presets of the same orders unless --schemes names others
    schemes = ([s for s in args.schemes if s not in ("fd5", "p1fem")]
               if any(a.startswith("--schemes") for a in argv) else ["lsq", "lsq4", "lsq6"])
    degrees = args.peer_degrees or list(PEER_DEGREES)
    say(f"bench: the peer (pycompadre GMLS, degrees {degrees}) beside {', '.join(schemes)}, "
        f"{args.layout} particles, seed {args.seed}, N = "
        f"{', '.join(f'{n:,}' for n in args.particles)}")
    load0 = load_average()
    rows: list[dict] = []
    for n in args.particles:  # the outputs are rewritten after every N: kept if stopped
        rows += peer_study(comm, [n], args.solutions, schemes, degrees, python,
                           args.layout, args.seed, petsc_options, log=say)
        if args.summary:
            summary = {"peer": rows, "machine": machine_info(), "date": utc_now(),
                       "load": load_average()}
            _on_rank0(comm, lambda s=summary: write_json(args.summary, s))
        if args.peer_doc:
            command = _command(comm, argv, petsc_options)
            load = f"{_fmt_load(load0)} at the start, {_fmt_load(load_average())} at the end"
            text = peer_report(rows, command, load, args.peer_note)
            _on_rank0(comm, lambda t=text: write_text(args.peer_doc, t))


def _command(comm, argv: list[str], petsc_options: dict | None) -> str:
    """The command line of this run, for the pages it writes."""
    import shlex

    return (f"mpiexec -n {comm.Get_size()} python -m sphpetsc bench " + shlex.join(argv)
            + "".join(f" -{k} {v}" if v is not None else f" -{k}"
                      for k, v in (petsc_options or {}).items()))


def _fmt_load(load) -> str:
    """The 1-minute load average of :func:`load_average`'s answer."""
    if isinstance(load, (list, tuple)) and load:
        return f"{load[0]:.1f}"
    return str(load)


def _merge(args) -> None:
    results, ttas = split_results(load_results(args.merge))
    if args.summary:
        write_json(args.summary, results)
    for e in results:
        print(format_entry(e), flush=True)
    for t in ttas:
        print(format_tta(t), flush=True)
    _write_reports(args, results, ttas)
