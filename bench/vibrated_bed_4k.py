#!/usr/bin/env python3
"""vibrated-bed-4k: tribocal against LIGGGHTS 3.8 on the same machine, in one sitting.

Runs the benchmark system of ../shared/peers/liggghts/ (4000 spheres, d = 1 mm, glass cylinder
R = 15 mm, 20 Hz, A = 1.5 mm) with both codes from the same packing (gen_init.py), interleaved:
per round LIGGGHTS 1 rank, tribocal 1 thread, tribocal 2 threads, LIGGGHTS 2 ranks. The timed part
is the vibration phase (50,000 steps after 25,000 settling steps) in both codes.

Prints, per run and as medians: particle-steps per second, the ratio tribocal / LIGGGHTS at 1 and
2 threads/ranks, and the physics figures of both codes (per-period averages of the centre-of-mass
height and the translational kinetic energy per particle, container frame, samples every 200 steps).
With --scaling it then runs tribocal alone at 4k, 16k and 64k particles (same bed density, wider
container) and prints the cost per particle-step and the memory per particle.

usage: python3 bench/vibrated_bed_4k.py [--rounds 2] [--nvib 50000] [--scaling] [--skip-peer]
needs: build/release/apps/tribocal (scripts/run_tests.sh or cmake --build --preset release),
       liggghts and mpirun (TRIBOCAL_WITH_PEERS=1 scripts/install_deps.sh), python3.
"""
import argparse
import csv
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
N_4K = 4000
PERIOD_SAMPLES = 125  # 0.05 s period / 200 steps of 2e-6 s


def run(cmd, cwd, env=None, log=None):
    t0 = time.time()
    with open(log, "w") if log else open(os.devnull, "w") as out:
        proc = subprocess.run(cmd, cwd=cwd, env=env, stdout=out, stderr=subprocess.STDOUT)
    if proc.returncode != 0:
        sys.exit("bench: command failed (%d): %s (see %s)" % (proc.returncode, " ".join(cmd), log))
    return time.time() - t0


def load():
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


# ---------------------------------------------------------------- LIGGGHTS
def liggghts_run(work, tag, ranks, nvib):
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    cmd = ["liggghts", "-in", "in.vibrated_bed_4k", "-var", "nvib", str(nvib), "-var", "tag", tag,
           "-log", "log." + tag]
    if ranks > 1:
        cmd = ["mpirun", "--oversubscribe", "-np", str(ranks)] + cmd
    run(cmd, work, env, os.path.join(work, "stdout." + tag))
    with open(os.path.join(work, "log." + tag)) as f:
        text = f.read()
    loops = re.findall(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", text)
    loop_s, _, steps, atoms = loops[1]  # settle, vibrate (timed), then "run 0" for the final figures
    periods = []
    with open(os.path.join(work, "avg_%s.txt" % tag)) as f:
        for line in f:
            if line.startswith("#") or not line.strip():
                continue
            v = [float(x) for x in line.split()]
            # step zmean ketr kerot nbase ncyl nwtot
            periods.append({"zmean_mm": v[1] * 1e3, "ke_J": v[2], "wall_contacts": v[6]})
    return {"code": "LIGGGHTS", "tag": tag, "par": ranks, "loop_s": float(loop_s),
            "rate": int(atoms) * int(steps) / float(loop_s), "periods": periods}


# ---------------------------------------------------------------- tribocal
def tribocal_config(work, name, particle_file=None, count=N_4K, radius_m=0.015, nvib=50000, nsettle=25000):
    with open(os.path.join(ROOT, "data", "configs", "vibrated_bed_4k.toml")) as f:
        text = f.read()
    text = re.sub(r"(?m)^count = .*$", "count = %d" % count, text)
    text = re.sub(r"(?m)^radius_m = 0\.015$", "radius_m = %g" % radius_m, text)
    text = re.sub(r"(?m)^vibration_time_s = .*$", "vibration_time_s = %g" % (nvib * 2e-6), text)
    text = re.sub(r"(?m)^settle_time_s = .*$", "settle_time_s = %g" % (nsettle * 2e-6), text)
    text = re.sub(r"(?m)^directory = .*$", 'directory = "out_%s"' % name, text)
    text = re.sub(r"(?m)^snapshot_interval_s = .*$", "snapshot_interval_s = 0", text)
    if particle_file:
        text = re.sub(r'(?m)^method = .*$', 'method = "file"\nfile = "%s"' % particle_file, text)
    path = os.path.join(work, name + ".toml")
    with open(path, "w") as f:
        f.write(text)
    return path


def tribocal_run(work, config, tag, threads, binary):
    out = os.path.join(work, "out_" + tag)
    run([binary, "simulate", config, "-o", out, "-t", str(threads), "-q", "--no-plot"], work,
        log=os.path.join(work, "stdout." + tag))
    with open(os.path.join(out, "summary.json")) as f:
        summary = json.load(f)
    rows = list(csv.DictReader(open(os.path.join(out, "timeseries.csv"))))
    vib = [r for r in rows if float(r["vibration_time_s"]) > 0]
    n = summary["num_particles"]
    periods = []
    for p in range(len(vib) // PERIOD_SAMPLES):
        sel = vib[p * PERIOD_SAMPLES:(p + 1) * PERIOD_SAMPLES]
        periods.append({
            "zmean_mm": 1e3 * statistics.fmean(float(r["centre_of_mass_height_m"]) for r in sel),
            "ke_J": statistics.fmean(float(r["translational_kinetic_energy_J"]) for r in sel) / n,
            "wall_contacts": statistics.fmean(float(r["base_contacts"]) + float(r["side_contacts"])
                                              + float(r["lid_contacts"]) for r in sel)})
    return {"code": "tribocal", "tag": tag, "par": threads, "loop_s": summary["vibration_wall_s"],
            "rate": summary["particle_steps_per_s"], "periods": periods, "summary": summary}


def peer_packing(work, peer, n, radius_m):
    """A copy of the peer's gen_init.py and deck for n spheres in a cylinder of radius_m (same density)."""
    d = os.path.join(work, "peer_%d" % n)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(peer, "gen_init.py")) as f:
        gen = f.read()
    gen = re.sub(r"(?m)^N = \d+", "N = %d" % n, gen)
    gen = re.sub(r"(?m)^RCYL = [0-9.e-]+", "RCYL = %r" % radius_m, gen)
    with open(os.path.join(d, "gen_init.py"), "w") as f:
        f.write(gen)
    with open(os.path.join(peer, "in.vibrated_bed_4k")) as f:
        deck = f.read().replace("zcylinder 0.015", "zcylinder %r" % radius_m)
    with open(os.path.join(d, "in.vibrated_bed_4k"), "w") as f:
        f.write(deck)
    if not os.path.exists(os.path.join(d, "init_4000.xyz")):
        run([sys.executable, "gen_init.py"], d, log=os.path.join(d, "gen_init.log"))
    return d


def print_runs(runs):
    print("%-12s %-9s %5s %9s %14s" % ("tag", "code", "par", "loop_s", "particle-steps/s"))
    for r in runs:
        print("%-12s %-9s %5d %9.3f %14.4e" % (r["tag"], r["code"], r["par"], r["loop_s"], r["rate"]))


def median_rate(runs, code, par):
    rates = [r["rate"] for r in runs if r["code"] == code and r["par"] == par]
    return statistics.median(rates) if rates else float("nan")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=2, help="interleaved rounds of the 4 runs")
    ap.add_argument("--nvib", type=int, default=50000, help="timed vibration steps")
    ap.add_argument("--peer-dir", default=os.path.join(ROOT, "..", "shared", "peers", "liggghts"))
    ap.add_argument("--work", default=os.path.join(ROOT, "build", "bench_vibrated_bed_4k"))
    ap.add_argument("--binary", default=os.path.join(ROOT, "build", "release", "apps", "tribocal"))
    ap.add_argument("--skip-peer", action="store_true", help="tribocal only (no LIGGGHTS runs)")
    ap.add_argument("--scaling", action="store_true", help="also run 4k/16k/64k scaling")
    ap.add_argument("--scaling-nvib", type=int, default=10000)
    ap.add_argument("--scaling-peer", action="store_true",
                    help="scaling of both codes from the same packings (gen_init.py at 4k/16k/64k), 1 thread/rank")
    ap.add_argument("--scaling-nsettle", type=int, default=15000)
    args = ap.parse_args()

    work = os.path.abspath(args.work)
    os.makedirs(work, exist_ok=True)
    if not os.path.exists(args.binary):
        sys.exit("bench: %s not built (cmake --preset release && cmake --build --preset release)" % args.binary)
    peer = os.path.abspath(args.peer_dir)
    for f in ("in.vibrated_bed_4k", "gen_init.py"):
        shutil.copy(os.path.join(peer, f), work)
    if not os.path.exists(os.path.join(work, "init_4000.data")):
        run([sys.executable, "gen_init.py"], work, log=os.path.join(work, "gen_init.log"))
    use_peer = not args.skip_peer and shutil.which("liggghts") is not None
    if not args.skip_peer and not use_peer:
        print("bench: liggghts not found (TRIBOCAL_WITH_PEERS=1 scripts/install_deps.sh); tribocal only")

    print("machine: %d cores, load %s, %s" % (os.cpu_count(), load(), time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())))
    if float(load().split()[0]) > 0.5:
        print("bench: warning: the machine is busy; 2-thread/2-rank figures suffer most when a core is taken")
    config = tribocal_config(work, "tribocal_4k", particle_file=os.path.join(work, "init_4000.xyz"), nvib=args.nvib)
    runs = []
    for k in range(args.rounds):
        sequence = [("lig", 1), ("tri", 1), ("tri", 2), ("lig", 2)]
        for code, par in sequence:
            tag = "%s_%d_r%d" % (code, par, k)
            print("  run %-10s load %s" % (tag, load()), flush=True)
            if code == "lig":
                if use_peer:
                    runs.append(liggghts_run(work, tag, par, args.nvib))
            else:
                runs.append(tribocal_run(work, config, tag, par, args.binary))

    if runs:
        print("\n== throughput (timed vibration phase, %d steps, 4000 particles)" % args.nvib)
        print_runs(runs)
        print("\nmedians:")
        for par in (1, 2):
            t = median_rate(runs, "tribocal", par)
            line = "  %d thread(s)/rank(s): tribocal %.4e" % (par, t)
            if use_peer:
                lg = median_rate(runs, "LIGGGHTS", par)
                line += "  LIGGGHTS %.4e  ratio tribocal/LIGGGHTS = %.2f" % (lg, t / lg)
            print(line)

        print("\n== physics: per-period averages (container frame)")
        print("%-12s %6s %12s %14s %12s" % ("tag", "period", "mean z [mm]", "KE/particle [J]", "wall contacts"))
        for r in runs:
            for p, v in enumerate(r["periods"]):
                print("%-12s %6d %12.4f %14.4e %12.1f" % (r["tag"], p + 1, v["zmean_mm"], v["ke_J"], v["wall_contacts"]))
        if use_peer:
            ref = next(r for r in runs if r["code"] == "LIGGGHTS" and r["par"] == 1)
            print("\nrelative to %s:" % ref["tag"])
            for r in runs:
                if r["code"] != "tribocal":
                    continue
                diffs = []
                for p, v in enumerate(r["periods"][:len(ref["periods"])]):
                    q = ref["periods"][p]
                    diffs.append("P%d z %+.2f %% KE %+.2f %%" % (p + 1, 100 * (v["zmean_mm"] / q["zmean_mm"] - 1),
                                                              100 * (v["ke_J"] / q["ke_J"] - 1)))
                print("  %-12s %s" % (r["tag"], "; ".join(diffs)))

    if args.scaling:
        print("\n== scaling (tribocal, same bed density, container radius x sqrt(N/4000), %d timed steps)" % args.scaling_nvib)
        print("%8s %8s %5s %14s %12s %12s %14s" % ("N", "R [mm]", "thr", "particle-steps/s", "ns/p-step",
                                                 "peak RSS MiB", "arrays B/part"))
        base_rss = None
        for n, radius in ((4000, 0.015), (16000, 0.030), (64000, 0.060)):
            cfg = tribocal_config(work, "scale_%d" % n, count=n, radius_m=radius, nvib=args.scaling_nvib)
            for threads in (1, 2):
                r = tribocal_run(work, cfg, "scale_%d_t%d" % (n, threads), threads, args.binary)
                s = r["summary"]
                rss = s["peak_rss_kib"] / 1024.0
                if n == 4000 and threads == 1:
                    base_rss = s["peak_rss_kib"]
                print("%8d %8.0f %5d %14.4e %12.1f %12.1f %14.0f" % (n, radius * 1e3, threads, r["rate"],
                                                                    1e9 / r["rate"] * threads, rss,
                                                                    s["memory_bytes"] / n), flush=True)
                if n == 64000 and threads == 1 and base_rss:
                    print("%8s peak RSS growth 4k -> 64k: %.0f B per added particle" %
                          ("", (s["peak_rss_kib"] - base_rss) * 1024.0 / (64000 - 4000)))
        print("(ns/p-step is core-time: wall time x threads / particle-steps)")

    if args.scaling_peer and use_peer:
        print("\n== scaling, both codes, same packings (gen_init.py), 1 thread/rank, %d settling + %d timed steps"
              % (args.scaling_nsettle, args.scaling_nvib))
        print("%8s %16s %10s %16s %10s %7s" % ("N", "tribocal p-s/s", "ns/p-s", "LIGGGHTS p-s/s", "ns/p-s", "ratio"))
        for n, radius in ((4000, 0.015), (16000, 0.030), (64000, 0.060)):
            d = peer_packing(work, peer, n, radius)
            cfg = tribocal_config(work, "peer_scale_%d" % n, particle_file=os.path.join(d, "init_4000.xyz"),
                                  count=n, radius_m=radius, nvib=args.scaling_nvib, nsettle=args.scaling_nsettle)
            t = tribocal_run(work, cfg, "peer_scale_%d" % n, 1, args.binary)
            env = dict(os.environ)
            run(["liggghts", "-in", "in.vibrated_bed_4k", "-var", "nsettle", str(args.scaling_nsettle), "-var", "nvib",
                 str(args.scaling_nvib), "-var", "tag", "s", "-log", "log.s"], d, env, os.path.join(d, "stdout.s"))
            with open(os.path.join(d, "log.s")) as f:
                loop_s = float(re.findall(r"Loop time of ([0-9.eE+-]+) on", f.read())[1])
            lig = n * args.scaling_nvib / loop_s
            print("%8d %16.4e %10.1f %16.4e %10.1f %7.2f" % (n, t["rate"], 1e9 / t["rate"], lig, 1e9 / lig, t["rate"] / lig),
                  flush=True)


if __name__ == "__main__":
    main()
