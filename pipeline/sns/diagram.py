"""Wiring diagram of a network spec (matplotlib; saved as SVG).

Excitatory synapses (E_s above the postsynaptic rest) are red with an arrowhead, hyperpolarizing ones
blue with a bar, shunting ones (E_s at rest) purple, dashed, with a bar. Neuron positions come from
``spec.metadata["layout"]`` (``{neuron: [column, row]}``, row 0 at the top) when it covers every neuron;
otherwise neurons are placed in columns by their distance from the network's inputs and sources.
"""

from __future__ import annotations

from pathlib import Path

from matplotlib.figure import Figure
from matplotlib.patches import Circle, FancyArrowPatch

from pipeline.sns.model import NetworkSpec

COLORS = {"excitatory": "#c0392b", "inhibitory": "#2557a7", "modulatory": "#7d3c98"}
_NODE_RADIUS = 0.26


def synapse_kind(spec: NetworkSpec, synapse) -> str:
    """``"excitatory"``, ``"inhibitory"`` or ``"modulatory"`` from E_s relative to the postsynaptic rest."""
    delta_E = synapse.E_s - spec.neuron(synapse.post).E_r
    return "excitatory" if delta_E > 0 else "inhibitory" if delta_E < 0 else "modulatory"


def _svg_id(prefix: str, name: str) -> str:
    return f"{prefix}-{name.replace('->', '--')}"


def _rim_points(a, b):
    """Where the straight line between two node centres leaves the first circle and meets the second."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    length = max((dx * dx + dy * dy) ** 0.5, 1e-9)
    ux, uy = dx / length, dy / length
    return (a[0] + _NODE_RADIUS * ux, a[1] + _NODE_RADIUS * uy), (
        b[0] - _NODE_RADIUS * ux,
        b[1] - _NODE_RADIUS * uy,
    )


def layout(spec: NetworkSpec) -> dict[str, tuple[float, float]]:
    """Neuron positions (x, y) with y growing downwards."""
    given = spec.metadata.get("layout", {})
    if all(n in given for n in spec.neuron_names):
        return {n: (float(given[n][0]), float(given[n][1])) for n in spec.neuron_names}
    # Columns by breadth-first distance from the inputs and from neurons without incoming synapses
    # (then from any neuron not reached yet), so loops cannot stall the layout.
    targets: dict[str, list[str]] = {n: [] for n in spec.neuron_names}
    has_input = set()
    for syn in spec.synapses:
        targets[syn.pre].append(syn.post)
        if syn.pre != syn.post:
            has_input.add(syn.post)
    starts = list(spec.inputs) + [n for n in spec.neuron_names if n not in has_input and n not in spec.inputs]
    depth: dict[str, int] = {}
    for start in starts + list(spec.neuron_names):
        if start in depth:
            continue
        depth[start] = 0
        queue = [start]
        while queue:
            n = queue.pop(0)
            for m in targets[n]:
                if m not in depth:
                    depth[m] = depth[n] + 1
                    queue.append(m)
    rows: dict[int, int] = {}
    pos = {}
    for n in spec.neuron_names:
        pos[n] = (float(depth[n]), float(rows.get(depth[n], 0)))
        rows[depth[n]] = rows.get(depth[n], 0) + 1
    return pos


def draw_network(spec: NetworkSpec, ax=None) -> dict:
    """Draw the wiring of ``spec``; returns the artists (for tests) and the axes.

    Returns
    -------
    dict with ``"ax"``, ``"neurons"`` (name -> Circle), ``"synapses"`` (name -> FancyArrowPatch) and
    ``"positions"`` (name -> (x, y), y downwards).
    """
    pos = layout(spec)
    if ax is None:
        xs = [p[0] for p in pos.values()]
        ys = [p[1] for p in pos.values()]
        fig = Figure(figsize=(2.0 + 1.9 * (max(xs) - min(xs) + 1), 1.5 + 1.3 * (max(ys) - min(ys) + 1)))
        ax = fig.add_subplot()
    neurons, synapses = {}, {}
    inputs, outputs = set(spec.inputs), {}
    for out_name, neuron in spec.outputs.items():
        outputs.setdefault(neuron, []).append(out_name)
    for n in spec.neurons:
        x, y = pos[n.name]
        circle = Circle(
            (x, y),
            _NODE_RADIUS,
            facecolor="#fdf2d0" if n.name in inputs else "#ffffff",
            edgecolor="black",
            linewidth=1.4 if n.name in outputs else 0.8,
            zorder=3,
        )
        circle.set_gid(_svg_id("neuron", n.name))
        ax.add_patch(circle)
        neurons[n.name] = circle
        ax.text(x, y, n.name, ha="center", va="center", fontsize=6.5, zorder=4)
        notes = []
        if n.I_tonic:
            notes.append(f"I={n.I_tonic:g} nA")
        if n.C_m / n.G_m != 5.0:
            notes.append(f"τ={n.C_m / n.G_m:g} ms")
        if notes:
            ax.text(
                x, y + _NODE_RADIUS + 0.1, ", ".join(notes), ha="center", va="top", fontsize=5.5, zorder=4
            )
        if n.name in inputs:
            ax.annotate(
                "", xy=(x - _NODE_RADIUS, y), xytext=(x - 0.7, y), arrowprops={"arrowstyle": "->", "lw": 0.8}
            )
            ax.text(x - 0.72, y - 0.08, "I_app", ha="right", va="bottom", fontsize=5.5)
        if n.name in outputs:
            ax.annotate(
                "", xy=(x + 0.75, y), xytext=(x + _NODE_RADIUS, y), arrowprops={"arrowstyle": "->", "lw": 1.2}
            )
            ax.text(
                x + 0.78, y, "\n".join(outputs[n.name]), ha="left", va="center", fontsize=6.5, weight="bold"
            )
    for s in spec.synapses:
        kind = synapse_kind(spec, s)
        rad = 0.0 if s.pre != s.post else 1.5
        # Bend every other direction of a reciprocal pair so both stay visible.
        if any(t.pre == s.post and t.post == s.pre for t in spec.synapses):
            rad = 0.25
        arrow = FancyArrowPatch(
            *_rim_points(pos[s.pre], pos[s.post]),
            arrowstyle="-|>,head_length=0.5,head_width=0.25"
            if kind == "excitatory"
            else "-[,widthB=0.6,lengthB=0.0",
            mutation_scale=12,
            color=COLORS[kind],
            linestyle="--" if kind == "modulatory" else "-",
            linewidth=0.9 if kind == "excitatory" else 1.1,
            shrinkA=0,
            shrinkB=0,
            connectionstyle=f"arc3,rad={rad}",
            zorder=2,
        )
        arrow.set_gid(_svg_id(f"synapse-{kind}", s.name))
        ax.add_patch(arrow)
        synapses[s.name] = arrow
        if s.study_numbers:
            (x0, y0), (x1, y1) = pos[s.pre], pos[s.post]
            ax.text(
                0.55 * x0 + 0.45 * x1,
                0.55 * y0 + 0.45 * y1,
                "#" + ",".join(map(str, s.study_numbers)),
                fontsize=5.5,
                color=COLORS[kind],
                ha="center",
                va="center",
                zorder=4,
                bbox={"boxstyle": "round,pad=0.1", "fc": "white", "ec": "none", "alpha": 0.8},
            )
    halves = spec.metadata.get("halves", {})
    if halves:
        top = min(y for n, (_, y) in pos.items() if halves.get(n) == "ccw")
        bottom = max(y for n, (_, y) in pos.items() if halves.get(n) == "cw")
        left = min(x for x, _ in pos.values())
        ax.text(left - 0.9, top - 0.55, "CCW half (active for φ > 0)", fontsize=8, weight="bold", va="bottom")
        ax.text(left - 0.9, bottom + 0.55, "CW half (active for φ < 0)", fontsize=8, weight="bold", va="top")
    for kind, color in COLORS.items():
        ax.plot([], [], color=color, linestyle="--" if kind == "modulatory" else "-", label=kind)
    ax.legend(loc="lower right", fontsize=6, frameon=False)
    xs = [p[0] for p in pos.values()]
    ys = [p[1] for p in pos.values()]
    ax.set_xlim(min(xs) - 1.3, max(xs) + 1.5)
    ax.set_ylim(max(ys) + 1.0, min(ys) - 1.0)  # row 0 at the top
    ax.set_aspect("equal")
    ax.axis("off")
    return {"ax": ax, "neurons": neurons, "synapses": synapses, "positions": pos}


def save_diagram(spec: NetworkSpec, path: str | Path) -> dict:
    """Draw ``spec`` and save it (SVG, or any format matplotlib infers from the suffix)."""
    drawn = draw_network(spec)
    fig = drawn["ax"].figure
    fig.tight_layout()
    fig.savefig(path)
    return drawn
