"""An operator's directive compiled into the node programs each drone runs (the Control Framework).

    python examples/directive_to_programs.py

The directive says what to optimize (minimum total power for an SINR floor, over motion, power and
routing); `decomposition.compile` turns it into one node-independent template and each node's
instance of it, and the centralized reference solves the same problem for comparison.
"""

from __future__ import annotations

import argparse

import decomposition
import swarm_env


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--node", default="A", help="the node whose program to print")
    args = parser.parse_args(argv)

    toy = swarm_env.scenarios.get("toy")  # the paper's §II-D example: A, B -> {C, D} -> E
    directive = decomposition.Directive(objective="min_power", layers=["motion", "physical", "network"],
                                        constraints={"min_sinr_db": 5.0}, hold=["A", "B", "E"])
    problems = directive.problems(toy)  # `validate` raises one DirectiveError listing them all
    print("directive problems:", problems or "none")
    program = decomposition.compile(directive, toy)
    print("=== template (every node runs this, with its own role) ===")
    print(program.template)
    print(f"=== node {args.node}'s instance ===")
    print(program.instantiate(args.node).text)

    state = decomposition.NetworkState.from_scenario(toy)
    reference = decomposition.solve_centralized(decomposition.Directive(
        objective="min_power", layers=["physical", "network"], constraints={"min_sinr_db": -3.0}), toy, state)
    print(f"centralized reference (fixed positions, SINR >= -3 dB): {reference.status}, "
          f"total power {reference.power_w.sum() * 1e3:.3f} mW")


if __name__ == "__main__":
    main()
