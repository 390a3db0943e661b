"""Print the runtime requirements declared in pyproject.toml, one per line.

Used by the Dockerfiles to install the (slow-changing) dependencies in their own
layer before the source is copied in, so editing code does not reinstall numpy,
opencv, torch, ...  The real `pip install .` that follows is still the source of
truth; this only warms the layer cache.

    python pyproject_requirements.py pyproject.toml [extra1,extra2]
"""

import sys
import tomllib


def main() -> None:
    path = sys.argv[1] if len(sys.argv) > 1 else "pyproject.toml"
    extras = [e.strip() for e in (sys.argv[2] if len(sys.argv) > 2 else "").split(",") if e.strip()]
    with open(path, "rb") as fh:
        project = tomllib.load(fh)["project"]
    requirements = list(project.get("dependencies", []))
    optional = project.get("optional-dependencies", {})
    for extra in extras:
        if extra not in optional:
            sys.exit(f"unknown extra {extra!r}; pyproject.toml defines: {', '.join(sorted(optional))}")
        requirements.extend(optional[extra])
    # Self-references such as "fleetcast[foo]" inside an extra are resolved by `pip install .`.
    name = project.get("name", "").lower()
    for req in requirements:
        if not req.lower().startswith((name + "[", name + " ", name + ";")) and req.lower() != name:
            print(req)


if __name__ == "__main__":
    main()
