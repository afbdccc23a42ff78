"""The package's size and its largest functions (lines, positional parameters), read with ast:
python tools/function_sizes.py src/evoseed."""
import ast, sys, pathlib
root = pathlib.Path(sys.argv[1])
rows = []
total = 0
for p in root.rglob("*.py"):
    src = p.read_text(); total += len(src.splitlines())
    for n in ast.walk(ast.parse(src)):
        if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)):
            rows.append((n.end_lineno - n.lineno + 1, f"{p.relative_to(root)}:{n.name}", len(n.args.args) + len(n.args.posonlyargs)))
rows.sort(reverse=True)
print("lines", total, "functions", len(rows))
for r in rows[:8]: print(r)
print("max positional params:", sorted(((r[2], r[1]) for r in rows), reverse=True)[:4])
