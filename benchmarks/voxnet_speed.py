"""Median time of one VoxNet forward+backward (training step) and one forward (inference)
on this machine's CPU, for several widths and batch sizes.

    .venv/bin/python benchmarks/voxnet_speed.py [--widths 16,24,48,64 ...] [--reps 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from contacthandover.contacts.voxnet import VoxNet, parameter_count


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--widths", nargs="+", default=["16,24,48,64"])
    ap.add_argument("--batches", default="1,2,4")
    ap.add_argument("--reps", type=int, default=5)
    args = ap.parse_args()
    torch.manual_seed(0)
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}")
    for w in args.widths:
        widths = tuple(int(x) for x in w.split(","))
        net = VoxNet(widths)
        opt = torch.optim.Adam(net.parameters(), 1e-3)
        print(f"widths {widths}: {parameter_count(net):,} parameters")
        for b in (int(x) for x in args.batches.split(",")):
            x = torch.rand(b, 5, 64, 64, 64)
            y = torch.randint(0, 3, (b, 64, 64, 64))
            wt = torch.tensor([1.0, 10.0])
            times, inf = [], []
            for _ in range(args.reps + 1):
                t0 = time.perf_counter()
                loss = torch.nn.functional.cross_entropy(net(x), y, wt, ignore_index=2)
                opt.zero_grad()
                loss.backward()
                opt.step()
                times.append(time.perf_counter() - t0)
                with torch.no_grad():
                    t0 = time.perf_counter()
                    net.eval()(x)
                    inf.append(time.perf_counter() - t0)
                    net.train()
            tr, fw = np.median(times[1:]), np.median(inf[1:])
            print(
                f"  batch {b}: train step {tr:.3f} s ({tr / b:.3f} s/sample), "
                f"forward {fw:.3f} s ({fw / b:.3f} s/sample)"
            )


if __name__ == "__main__":
    main()
