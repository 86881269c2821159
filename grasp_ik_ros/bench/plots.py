"""The benchmark's PNG plots, drawn from a run's results (``results.json``'s content).

Every imitation plot shows the default mode first and labelled as the default
(:func:`grasp_ik_ros.bench.labels.label`), next to the paper's modes and the baselines.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from grasp_ik_ros.bench.labels import IMITATION_METRICS, label, top_joint, top_joint_error
from grasp_ik_ros.bench.methods import DEFAULT_MODE, PAPER_CHOICE, TREE_MODES, ordered
from grasp_ik_ros.bench.profiles import PAPER_SECONDS

#: Line styles of the sweep plots, one per metric of :data:`IMITATION_METRICS`.
SWEEP_STYLES = ('s-', 'o--', '^-', 'D-')


def methods_table(results: dict) -> dict:
    """Method name -> held-out summary, all on the same queries (the baselines section's), else the modes'."""
    secs = results['sections']
    methods = secs.get('baselines', {}).get('methods') or secs.get('modes', {}).get('imitation', {})
    return {name: methods[name] for name in ordered(methods)}


def section_ok(secs: dict, name: str) -> bool:
    """True when a section ran and was neither skipped nor broken."""
    return name in secs and 'error' not in secs[name] and 'skipped' not in secs[name]


def _plain_log(ax, axis: str = 'both') -> None:
    """Log axes labelled with plain numbers at the decades only (no crowded minor labels)."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    fmt = FuncFormatter(lambda v, _: f'{v:g}')
    for name in ('x', 'y') if axis == 'both' else (axis,):
        ax_ = ax.xaxis if name == 'x' else ax.yaxis
        if (ax.get_xscale() if name == 'x' else ax.get_yscale()) == 'log':
            lo, hi = ax.get_xlim() if name == 'x' else ax.get_ylim()
            few = hi / max(lo, 1e-300) < 300  # under 2.5 decades: label 1, 2, 5 of each decade
            ax_.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0) if few else (1.0,)))
            ax_.set_major_formatter(fmt)
            ax_.set_minor_formatter(NullFormatter())


def _bold_default(labels) -> None:
    """The default mode's tick label in bold."""
    for text in labels:
        if text.get_text() == label(DEFAULT_MODE):
            text.set_fontweight('bold')


def _imitation_bars(ax, table: dict, metrics, title: str) -> None:
    """Grouped bars: one group per method (table order), one bar per metric."""
    names = list(table)
    w = 0.8 / len(metrics)
    x = np.arange(len(names))
    for k, (key, lab) in enumerate(metrics):
        vals = [table[n].get(key) if table[n].get(key) is not None else np.nan for n in names]
        ax.bar(x + (k - (len(metrics) - 1) / 2) * w, vals, w, label=lab)
    ax.set_xticks(x, [label(n) for n in names], rotation=25, ha='right')
    _bold_default(ax.get_xticklabels())
    ax.set_ylim(0, 1.05)
    distance = any(key.startswith('joint_distance') for key, _ in metrics)
    ax.set_ylabel('rate  /  RMS normalized joint distance' if distance else 'rate')
    ax.set_title(title)
    ax.legend(fontsize=8, loc='lower center', bbox_to_anchor=(0.5, 1.07), ncol=len(metrics), frameon=False)
    ax.grid(axis='y', alpha=0.3)


def _time_bars(ax, table: dict, paper_ms: float) -> None:
    names = list(table)
    x = np.arange(len(names))
    med = [table[n].get('time_ms_median') or np.nan for n in names]
    p95 = [table[n].get('time_ms_p95') or np.nan for n in names]
    ax.barh(x, med, color='tab:blue', label='median')
    ax.scatter(p95, x, color='k', marker='|', s=200, label='p95', zorder=3)
    ax.axvline(paper_ms, color='tab:red', ls='--', label=f'paper: {paper_ms:.0f} ms')
    ax.set_xscale('log')
    ax.set_yticks(x, [label(n) for n in names])
    _bold_default(ax.get_yticklabels())
    ax.invert_yaxis()
    ax.set_xlabel('time per query (ms, log)')
    ax.set_title('Time per query')
    ax.legend(fontsize=8, loc='lower center', bbox_to_anchor=(0.5, 1.07), ncol=3, frameon=False)
    ax.grid(axis='x', alpha=0.3, which='both')
    _plain_log(ax, 'x')


def _scale_panels(axes, secs: dict, paper_ms: float) -> None:
    """R against time, lazy against full tree, database size, finger count (those that ran)."""
    if section_ok(secs, 'sweeps'):
        ax = axes[0]
        for mode in TREE_MODES:
            rows = secs['sweeps'].get('R' if mode == DEFAULT_MODE else f'R_{mode}', [])
            if rows:
                ax.plot([r['resolution'] for r in rows], [r['time_ms_median'] for r in rows], 'o-',
                        label=label(mode), lw=2.5 if mode == DEFAULT_MODE else 1.2)
        ax.axhline(paper_ms, color='tab:red', ls='--', label='paper, R = 20')
        ax.set_xscale('log')
        ax.set_yscale('log')
        ax.set_xlabel('resolution R')
        ax.set_ylabel('median solve time (ms)')
        ax.set_title('Median solve time against R')
    if section_ok(secs, 'tree'):
        ax = axes[1]
        rows = secs['tree']['by_R']
        rr = [r['R'] for r in rows]
        ax.plot(rr, [r['full_nodes_median'] for r in rows], 's-', label='full tree')
        for mode, style in zip(secs['tree'].get('modes', []), ('o-', 'v-', '^-')):
            ax.plot(rr, [r.get(f'{mode}_nodes_median') for r in rows], style, label=f'{label(mode)}, lazy')
        ax.set_xscale('log')
        ax.set_yscale('log')
        ax.set_xlabel('resolution R')
        ax.set_ylabel('nodes generated (median)')
        ax.set_title('Lazy against full tree')
    if section_ok(secs, 'dbsize'):
        ax = axes[2]
        rows = secs['dbsize']['rows']
        nn = [r['examples'] for r in rows]
        ax.plot(nn, [r['nearest_ms_median'] for r in rows], 'o-', label='T = 5 nearest examples')
        ax.plot(nn, [r['solve_ms_median'] for r in rows], 's-',
                label=f'whole solve ({label(secs["dbsize"].get("mode", DEFAULT_MODE))})')
        ax.set_xscale('log')
        ax.set_yscale('log')
        ax.set_xlabel('examples in the database')
        ax.set_ylabel('median time (ms)')
        ax.set_title('Database size')
    if section_ok(secs, 'fingers') and secs['fingers']['rows']:
        ax = axes[3]
        rows = secs['fingers']['rows']
        nf = [r['fingers'] for r in rows]
        for mode, style in zip(secs['fingers'].get('modes', []), ('o-', 'v-', '^-')):
            ax.plot(nf, [r[mode]['time_ms_median'] for r in rows], style, label=f'{label(mode)} solve (ms)')
        ax.plot(nf, [r['full_tree']['build_ms_median'] for r in rows], 's-', label='full tree build (ms)')
        ax.plot(nf, [r['assignments'] for r in rows], 'k:', label='n! assignments')
        ax.set_yscale('log')
        ax.set_xticks(nf)
        ax.set_xlabel('fingers n')
        ax.set_title(f'Number of fingers ({secs["fingers"].get("data", "")} grasps)')
    for ax in axes:
        if not ax.has_data():
            ax.set_axis_off()
        else:
            ax.legend(fontsize=7)
            ax.grid(alpha=0.3, which='both')
            _plain_log(ax)


def _metric_lines(ax, xs, rows) -> None:
    for (key, lab), style in zip(IMITATION_METRICS, SWEEP_STYLES):
        ax.plot(xs, [r[key] if r[key] is not None else np.nan for r in rows], style, label=lab, ms=7, alpha=0.85)


def make_plots(results: dict, out: Path) -> list[str]:
    """Write the PNG plots of a run into ``out``; returns their file names."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    out = Path(out)
    secs = results['sections']
    data = results.get('data', {})
    written = []
    paper_ms = results.get('paper_seconds', PAPER_SECONDS) * 1e3
    src = data.get('source', '?')

    def save(fig, name, tight=True):
        if tight:
            fig.tight_layout()
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        written.append(name)

    table = methods_table(results)
    if table:
        fig, (ax, bx) = plt.subplots(1, 2, figsize=(13, 4.8), gridspec_kw={'width_ratios': [3, 2]})
        _imitation_bars(ax, table, IMITATION_METRICS, f'Imitation of the demonstrator on held-out queries ({src})')
        _time_bars(bx, table, paper_ms)
        save(fig, 'bench_methods.png')
    if section_ok(secs, 'leave_one_out') and secs['leave_one_out'].get('methods'):
        loo = secs['leave_one_out']
        fig, (ax, bx) = plt.subplots(1, 2, figsize=(13, 4.8), gridspec_kw={'width_ratios': [3, 2]})
        table = {n: loo['methods'][n] for n in ordered(loo['methods'])}
        _imitation_bars(ax, table, IMITATION_METRICS,
                        f'Leave-one-out: each of the {loo["queries"]} examples solved from the other '
                        f'{loo["database_size"]}')
        _time_bars(bx, table, paper_ms)
        save(fig, 'bench_leave_one_out.png')
    multi = secs.get('multi_assignment', {})
    if section_ok(secs, 'multi_assignment') and multi.get('methods'):
        fig, ax = plt.subplots(figsize=(10, 4.8))
        table = {n: multi['methods'][n] for n in ordered(multi['methods'])}
        _imitation_bars(ax, table, IMITATION_METRICS[1:3],
                        f'{multi["selected"]} of {multi["considered"]} held-out queries with >= 2 feasible '
                        'finger assignments')
        save(fig, 'bench_multi_assignment.png')
    if section_ok(secs, 'timing'):
        t = secs['timing']
        fig, ax = plt.subplots(figsize=(7.5, 4.4))
        for mode in ordered(t['modes']):
            d = t['modes'][mode]
            v = np.sort(np.asarray(d['times_ms']))
            ax.step(v, np.arange(1, len(v) + 1) / len(v), where='post', lw=2.5 if mode == DEFAULT_MODE else 1.2,
                    label=f'{label(mode)}: median {d["time_ms_median"]:.1f} ms, p95 {d["time_ms_p95"]:.1f} ms')
        ax.axvline(paper_ms, color='tab:red', ls='--', label=f'paper (R = 20): {paper_ms:.0f} ms')
        ax.set_xscale('log')
        ax.set_xlabel('solve time (ms, log)')
        ax.set_ylabel('share of queries')
        ax.set_title(f'Solve time, R = {t["R"]}, T = {t["T"]}, {t["examples"]} examples, {t["queries"]} queries')
        ax.legend(fontsize=8, loc='upper center', bbox_to_anchor=(0.5, -0.2), ncol=2, frameon=False)
        ax.grid(alpha=0.3, which='both')
        _plain_log(ax, 'x')
        save(fig, 'bench_time.png')
    if any(section_ok(secs, p) for p in ('sweeps', 'tree', 'dbsize', 'fingers')):
        fig, axes = plt.subplots(2, 2, figsize=(12, 8))
        _scale_panels(axes.ravel(), secs, paper_ms)
        save(fig, 'bench_scale.png')
    if section_ok(secs, 'sweeps'):
        sw = secs['sweeps']
        fig, axes = plt.subplots(1, 2, figsize=(12, 4.4))
        for ax, key, xlab in ((axes[0], 'alpha', 'alpha'), (axes[1], 'T', 'T (examples used)')):
            rows = sw[key]
            _metric_lines(ax, [r['alpha' if key == 'alpha' else 'examples_count'] for r in rows], rows)
            ax.set_xlabel(xlab)
            ax.set_ylim(0, 1.05)
            ax.grid(alpha=0.3)
            ax.set_title(f'{label(sw.get("mode", DEFAULT_MODE))}, against {xlab}')
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, fontsize=8, loc='lower center', ncol=4, frameon=False)
        fig.tight_layout(rect=(0, 0.07, 1, 1))
        save(fig, 'bench_sweeps.png', tight=False)
    if section_ok(secs, 'examples'):
        ex = secs['examples']
        rows = ex['rows']
        fig, ax = plt.subplots(figsize=(7.5, 5))
        xs = [r['examples'] for r in rows]
        _metric_lines(ax, xs, rows)
        paper = ex.get('by_mode', {}).get(PAPER_CHOICE)
        if paper:
            ax.plot([r['examples'] for r in paper], [r['posture_match'] for r in paper], 'x:', color='tab:green',
                    label=f'posture match, {label(PAPER_CHOICE)}')
        bx = ax.twinx()
        bx.plot(xs, [r['top_joint_error_median'] if r['top_joint_error_median'] is not None else np.nan
                     for r in rows], 'k--', label=f'{top_joint_error(data)} (right)')
        bx.set_ylabel(f'median {top_joint(data)} error ({data.get("top_joint_unit", "")})')
        bx.set_ylim(bottom=0)
        ax.set_xscale('log')
        ax.set_ylim(0, 1.05)
        ax.set_xlabel('examples in the database')
        ax.set_title(f'Number of examples ({label(ex.get("mode", DEFAULT_MODE))}, T = 5, {src})')
        h1, l1 = ax.get_legend_handles_labels()
        h2, l2 = bx.get_legend_handles_labels()
        ax.legend(h1 + h2, l1 + l2, fontsize=8, loc='upper center', bbox_to_anchor=(0.5, -0.14), ncol=3,
                  frameon=False)
        ax.grid(alpha=0.3, which='both')
        _plain_log(ax, 'x')
        save(fig, 'bench_examples.png')
    return written
