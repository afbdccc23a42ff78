"""evoseed's networks (``evoseed.policies.from_ini``) against evorobotpy2's own evonet on the same genotypes and inputs.

evorobotpy2 (github snolfi/evorobotpy2, GPL-3) is built outside this repository (docs/results.md section 9.2); its
``bin/net*.so`` is run by its own python, which this script starts on itself (``--side evonet``): random genotypes
N(0, 0.5) and inputs N(0, 3), 20 steps a network, its outputs written to a file; then ``from_ini`` runs the same
networks here and one line a network gives the largest difference and whether the outputs are the same bits.

    python tools/evonet_check.py --evorobotpy2 /work/ext/evorobotpy2 --python2 /work/ext/venv2/bin/python
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

#: name: (inputs, nhiddens, outputs, nlayers, nhiddens2, bias, architecture, afunction, out_type, clip)
NETWORKS = {
    "swingup 5-130-30-1": (5, 80, 1, 2, 30, 1, 0, 2, 3, 1),  # evorobotpy2's xswingup
    "three layers 4-6-6-6-2": (4, 6, 2, 3, 0, 1, 0, 2, 2, 0),
    "hopper 15-50-3": (15, 50, 3, 1, 0, 1, 0, 2, 3, 1),
    "lstm 3-10-1": (3, 10, 1, 1, 0, 1, 3, 3, 2, 0),  # ErDpole's
}
STEPS = 20


def evonet_side(evorobotpy2: Path, out: Path) -> None:
    """Run in evorobotpy2's python: its evonet's outputs."""
    sys.path.insert(0, str(evorobotpy2 / "bin"))
    import net  # evorobotpy2's Cython wrapper of lib/evonet.cpp

    rng = np.random.default_rng(42)
    saved = {}
    for k, (ni, nh, no, nl, nh2, bias, arch, af, ot, clip) in enumerate(NETWORKS.values()):
        nn = net.PyEvonet(1, 0, ni, nh * nl, no, nl, nh2, bias, arch, af, ot, 0, clip, 0, 0, 0.01, 1.0, 1, -1.0, 1.0)
        params = rng.normal(0, 0.5, nn.computeParameters())
        # evonet keeps pointers to these arrays: they must live as long as it runs
        ob, ac, activations = np.zeros(ni, np.float32), np.zeros(no, np.float32), np.zeros(ni + nh * nl + no)
        nn.copyGenotype(params)
        nn.copyInput(ob)
        nn.copyOutput(ac)
        nn.copyNeuronact(activations)
        nn.resetNet()
        xs = rng.normal(0, 3, (STEPS, ni)).astype(np.float32)
        actions = []
        for x in xs:
            ob[:] = x
            nn.updateNet()
            actions.append(ac.copy())
        saved[f"params{k}"], saved[f"xs{k}"], saved[f"actions{k}"] = params, xs, np.array(actions)
    np.savez(out, **saved)


def compare(outputs: Path, folder: Path) -> None:
    from evoseed.policies import from_ini

    ref = np.load(outputs)
    for k, (name, (ni, nh, no, nl, nh2, bias, arch, af, ot, clip)) in enumerate(NETWORKS.items()):
        ini = folder / f"net{k}.ini"
        ini.write_text(f"[EXP]\nenvironment = X\n[POLICY]\nnhiddens = {nh}\nnhiddens2 = {nh2}\nnlayers = {nl}\n"
                       f"bias = {bias}\narchitecture = {arch}\nafunction = {af}\nout_type = {ot}\nclip = {clip}\n")
        policy = from_ini(ini, ni, no)
        params = ref[f"params{k}"]
        if policy.nparams != len(params):
            print(f"{name}: evoseed has {policy.nparams} parameters, evonet {len(params)}")
            continue
        policy.set_params(params)
        policy.reset()
        actions = np.array([policy.act(x) for x in ref[f"xs{k}"]])
        diff = np.abs(actions.astype(np.float64) - ref[f"actions{k}"]).max()
        print(f"{name}: {len(params)} parameters, {STEPS} steps, max |evoseed - evonet| = {diff:.3g}, "
              f"same bits: {np.array_equal(actions, ref[f'actions{k}'])}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--evorobotpy2", required=True, type=Path, help="evorobotpy2's built checkout")
    parser.add_argument("--python2", help="the python of evorobotpy2's venv")
    parser.add_argument("--side", choices=("evonet",), help=argparse.SUPPRESS)
    parser.add_argument("--out", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.side == "evonet":
        evonet_side(args.evorobotpy2, args.out)
        return
    with tempfile.TemporaryDirectory() as folder:
        outputs = Path(folder) / "evonet.npz"
        subprocess.run([args.python2, __file__, "--evorobotpy2", str(args.evorobotpy2), "--side", "evonet",
                        "--out", str(outputs)], check=True, stdout=subprocess.DEVNULL)
        compare(outputs, Path(folder))


if __name__ == "__main__":
    main()
