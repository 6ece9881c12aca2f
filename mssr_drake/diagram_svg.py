"""A Drake Diagram drawn as SVG, without Graphviz (``diagram.svg`` in the result folders, as
Drake's ``hardware_sim --graphviz`` draws its station).

Every leaf system is a box with its input ports on the left and its output ports on the
right; the diagrams that hold them (the station, the navigation) are framed boxes side by
side, in the order the top diagram holds them, and the leaves the top diagram holds itself
(the loggers) a last column. Within a frame the leaves stand in columns by the longest
chain of connections that leads to them (a connection that closes a loop does not count),
each column's boxes ordered by where their inputs come from. Each connection is drawn from
the output port of the leaf that computes it to the input port of every leaf that reads it,
through the diagrams' exported ports.
"""

from xml.sax.saxutils import escape

from pydrake.systems.framework import Diagram

BOX_WIDTH, ROW, HEADER, GAP_X, GAP_Y, FRAME_PAD = 230, 13, 20, 90, 16, 24


def _leaves(diagram: Diagram, path=()):
    """(leaf system, the names of the diagrams it lies in) of every leaf, depth first."""
    for system in diagram.GetSystems():
        if isinstance(system, Diagram):
            yield from _leaves(system, path + (system.get_name(),))
        else:
            yield system, path


def _source(system, port_index):
    """The leaf output port (system, index) an output port of ``system`` is."""
    while isinstance(system, Diagram):
        system, port_index = system.get_output_port_locator(port_index)
    return system, int(port_index)


def _sinks(system, port_index):
    """The leaf input ports (system, index) an input port of ``system`` feeds."""
    if not isinstance(system, Diagram):
        return [(system, int(port_index))]
    out = []
    for inner, index in system.GetInputPortLocators(port_index):
        out += _sinks(inner, index)
    return out


def _connections(diagram: Diagram):
    """Every connection as ((leaf, output index), (leaf, input index)), inner ones too."""
    edges = []
    for (dst, dst_index), (src, src_index) in diagram.connection_map().items():
        source = _source(src, src_index)
        edges += [(source, sink) for sink in _sinks(dst, dst_index)]
    for system in diagram.GetSystems():
        if isinstance(system, Diagram):
            edges += _connections(system)
    return edges


def _columns(nodes, edges):
    """Each node's column: the longest chain of edges within ``nodes`` leading to it, the
    edges that close a loop (found by a depth-first search from the sources) left out."""
    succ = {n: [] for n in nodes}
    for a, b in edges:
        if a in succ and b in succ and a != b:
            succ[a].append(b)
    state, order, back = {}, [], set()

    def visit(n):
        state[n] = 1
        for m in succ[n]:
            if state.get(m) == 1:
                back.add((n, m))
            elif m not in state:
                visit(m)
        state[n] = 2
        order.append(n)

    has_pred = {b for a in succ for b in succ[a]}
    for n in [n for n in nodes if n not in has_pred] + list(nodes):
        if n not in state:
            visit(n)
    column = {n: 0 for n in nodes}
    for n in reversed(order):
        for m in succ[n]:
            if (n, m) not in back:
                column[m] = max(column[m], column[n] + 1)
    return column


def diagram_svg(diagram: Diagram, *, title: str = "") -> str:
    """``diagram`` as an SVG document (text)."""
    leaves = list(_leaves(diagram))
    edges = [((a, i), (b, j)) for (a, i), (b, j) in _connections(diagram)]
    group_of = {id(s): (path[0] if path else "") for s, path in leaves}
    groups = []
    for s, path in leaves:
        g = path[0] if path else ""
        if g not in groups:
            groups.append(g)
    groups = [g for g in groups if g] + ([""] if "" in groups else [])
    by_id = {id(s): s for s, _ in leaves}
    pos, frames = {}, []
    x0 = FRAME_PAD
    for g in groups:
        members = [id(s) for s, _ in leaves if group_of[id(s)] == g]
        column = _columns(members, [(id(a), id(b)) for (a, _), (b, _) in edges])
        n_columns = max(column.values()) + 1 if column else 1
        y_top = FRAME_PAD + 30
        heights = {}
        for k in range(n_columns):
            ids = [m for m in members if column[m] == k]
            # ordered by the mean height of what feeds them (placed already)
            def feed(m):
                ys = [pos[id(a)][1] for (a, _), (b, _) in edges if id(b) == m and id(a) in pos]
                return sum(ys) / len(ys) if ys else 0.0
            ids.sort(key=feed)
            y = y_top
            for m in ids:
                s = by_id[m]
                h = HEADER + ROW * max(s.num_input_ports(), s.num_output_ports(), 1) + 6
                pos[m] = (x0 + FRAME_PAD + k * (BOX_WIDTH + GAP_X), y, h)
                y += h + GAP_Y
            heights[k] = y
        width = n_columns * (BOX_WIDTH + GAP_X) - GAP_X + 2 * FRAME_PAD
        frames.append((g, x0, FRAME_PAD, width, max(heights.values(), default=y_top)
                       - FRAME_PAD + FRAME_PAD))
        x0 += width + GAP_X
    total_w = x0 - GAP_X + FRAME_PAD
    total_h = max((f[2] + f[4] for f in frames), default=100) + FRAME_PAD
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{total_w}" height="{total_h}" '
           f'viewBox="0 0 {total_w} {total_h}" font-family="sans-serif" font-size="10">',
           f'<title>{escape(title or diagram.get_name())}</title>',
           '<rect width="100%" height="100%" fill="white"/>']
    for g, x, y, w, h in frames:
        out.append(f'<g class="frame"><rect x="{x}" y="{y}" width="{w}" height="{h}" rx="8" '
                   f'fill="#f4f6fa" stroke="#8a94a6"/><text x="{x + 10}" y="{y + 18}" '
                   f'font-size="13" font-weight="bold">{escape(g or diagram.get_name())}</text>'
                   f'</g>')

    def port_y(m, index):
        return pos[m][1] + HEADER + ROW * index + ROW / 2 + 2

    for (a, i), (b, j) in edges:
        if id(a) not in pos or id(b) not in pos:
            continue
        x1, y1 = pos[id(a)][0] + BOX_WIDTH, port_y(id(a), i)
        x2, y2 = pos[id(b)][0], port_y(id(b), j)
        bend = max(40.0, abs(x2 - x1) / 2)
        out.append(f'<path class="connection" d="M{x1:.1f},{y1:.1f} C{x1 + bend:.1f},{y1:.1f} '
                   f'{x2 - bend:.1f},{y2:.1f} {x2:.1f},{y2:.1f}" fill="none" stroke="#3b6fb6" '
                   f'stroke-opacity="0.55"><title>{escape(a.get_output_port(i).get_name())} → '
                   f'{escape(b.get_input_port(j).get_name())}</title></path>')
    fed_by = {}
    for (a, i), (b, _) in edges:
        fed_by.setdefault(id(b), []).append(a.get_output_port(i).get_name())
    for m, (x, y, h) in pos.items():
        s = by_id[m]
        name = s.get_name()
        kind = type(s).__name__
        if name.startswith("drake/"):        # unnamed (a logger): by what it reads
            name = f"{kind}: {', '.join(fed_by.get(m, [])) or '-'}"
        out.append(f'<g class="system"><title>{escape(kind)}</title>'
                   f'<rect x="{x}" y="{y}" width="{BOX_WIDTH}" height="{h}" rx="4" '
                   f'fill="white" stroke="#333"/>'
                   f'<text x="{x + BOX_WIDTH / 2}" y="{y + 14}" text-anchor="middle" '
                   f'font-weight="bold">{escape(name[:40])}</text>')
        for k in range(s.num_input_ports()):
            out.append(f'<text x="{x + 4}" y="{port_y(m, k) + 3:.1f}">'
                       f'{escape(s.get_input_port(k).get_name()[:30])}</text>')
        for k in range(s.num_output_ports()):
            out.append(f'<text x="{x + BOX_WIDTH - 4}" y="{port_y(m, k) + 3:.1f}" '
                       f'text-anchor="end">{escape(s.get_output_port(k).get_name()[:30])}</text>')
        out.append("</g>")
    out.append("</svg>")
    return "\n".join(out)
