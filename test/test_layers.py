"""The package's import graph: each layer imports only layers below it, and nothing cycles.

Every import counts, at module top or inside a function, so a cycle cannot hide in a
function-local import.
"""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / 'quad_ftc'

# Lowest first. A module may import its own layer and any layer earlier in this list.
LAYERS = [
    ('base', ['quad_ftc', 'quad_ftc.core', 'quad_ftc.core.jit', 'quad_ftc.core.timing']),
    ('config', ['quad_ftc.core.config']),
    ('model', ['quad_ftc.core.model']),
    ('control', ['quad_ftc.core.control']),
    ('sim', ['quad_ftc.core.sim']),
    ('score', ['quad_ftc.core.score']),
    ('bag', ['quad_ftc.bag']),
    ('analysis', ['quad_ftc.analysis']),
    ('campaign', ['quad_ftc.campaign']),
    ('graph', ['quad_ftc.graph', 'quad_ftc.node_list']),
    ('recording', ['quad_ftc.recording']),
    ('ros', ['quad_ftc.ros']),
    ('nodes', ['quad_ftc.nodes']),
    ('cli', ['quad_ftc.launcher', 'quad_ftc.cli']),
]


def module_name(path):
    parts = list(path.relative_to(PACKAGE.parent).with_suffix('').parts)
    if parts[-1] == '__init__':
        parts.pop()
    return '.'.join(parts)


def layer_of(module):
    """Return the layer index of ``module``: the longest prefix that names one wins."""
    best = None
    for index, (_, prefixes) in enumerate(LAYERS):
        for prefix in prefixes:
            if module == prefix or module.startswith(prefix + '.'):
                if best is None or len(prefix) > best[1]:
                    best = (index, len(prefix))
    assert best is not None, f'{module}: in no layer of test_layers.LAYERS'
    return best[0]


def imported_modules(path, modules):
    """Return the package modules ``path`` imports (``from a import b``: b if a module)."""
    tree = ast.parse(path.read_text(), str(path))
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.startswith('quad_ftc'))
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if not node.module.startswith('quad_ftc'):
                continue
            for alias in node.names:
                candidate = f'{node.module}.{alias.name}'
                found.add(candidate if candidate in modules else node.module)
    return found


def import_graph():
    files = {module_name(p): p for p in PACKAGE.rglob('*.py')}
    return {name: imported_modules(path, files) - {name} for name, path in files.items()}


def test_every_import_points_down_or_sideways():
    upward = []
    for module, imports in sorted(import_graph().items()):
        for target in sorted(imports):
            if layer_of(target) > layer_of(module):
                upward.append(f'{module} ({LAYERS[layer_of(module)][0]}) imports {target} '
                              f'({LAYERS[layer_of(target)][0]})')
    assert not upward, 'imports up the layers:\n' + '\n'.join(upward)


def test_no_import_cycle():
    graph = import_graph()
    # A package's __init__ importing its own submodules is how packages re-export; the
    # cycle that matters runs between modules.
    edges = {m: {t for t in ts if not m or not t.startswith(m + '.')} for m, ts in graph.items()}
    state, stack, cycles = {}, [], []

    def visit(module):
        state[module] = 'open'
        stack.append(module)
        for target in sorted(edges.get(module, ())):
            if state.get(target) == 'open':
                cycles.append(' -> '.join(stack[stack.index(target):] + [target]))
            elif target not in state:
                visit(target)
        stack.pop()
        state[module] = 'done'

    for module in sorted(edges):
        if module not in state:
            visit(module)
    assert not cycles, 'import cycles:\n' + '\n'.join(cycles)


def test_the_layers_name_every_module():
    for module in import_graph():
        layer_of(module)
