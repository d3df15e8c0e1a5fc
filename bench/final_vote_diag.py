#!/usr/bin/python3
"""Variants of decompose's final-v vote, replayed in numpy on a `--no-vote-final-v` output (#5).

    /usr/bin/python3 bench/final_vote_diag.py SCENE OUT [--json REPORT] [--default-out OUT2]

OUT must come from `sunshift decompose SCENE -o OUT --no-vote-final-v` (each view's v after every
pass, before the final-v vote). The vote is VoteFinalVisibilityAcrossViews
(intrinsic/multiview_vote.cc) rebuilt here: for every proxy-covered pixel p of view A that the photo
marks valid, its proxy point X; every other view B votes with its v sampled bilinearly at X's
projection where X is in front of B, B sees the side of X's triangle that A sees, X's depth is
within 0.5 % of B's bilinear proxy depth there (z-buffer), the four pixels are valid,
proxy-covered and have v in [0, 1], and max over RGB |ln(I_A + eps) - ln(I_B + eps)| <= 0.2.
p's own v joins the voters; where the mean is farther than `margin` from 1/2 on the other side of
1/2 from p's v, p moves. With --default-out (decompose's default output of the same binary), the
replay's v < 1/2 is compared pixel by pixel against decompose's (the replay is checked, not assumed).

What it measures (eval's F1: mean over views of per-view F1 on proxy-covered, non-sky, unclipped
pixels; views 6-10 separately):
  margins 0.05 / 0.1 / 0.2 of the one-round vote;
  the vote iterated: round k's voters are round k-1's voted v, the pixels moved per round;
  the vote from the other views' GT v (an oracle: what a second pass whose evidence were right
    could reach through this machinery), with the pixel's own v counted or not;
  the pixels the vote moves, split by zone (FA / TERM / SUN as bench/f1_map.py), direction and
    right/wrong against GT, and by voter count.
"""
import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import boundary_diag as bd  # noqa: E402
import facing_diag as fd  # noqa: E402

HARD_VIEWS = {f"view_{k:03d}" for k in range(6, 11)}
ZONES = ("FA", "TERM", "SUN")
PHOTO_TOLERANCE, DEPTH_SLACK, EPS = 0.2, 0.005, 1e-3


def load(scene_dir, out_dir):
    proxy = fd.load_proxy(scene_dir)
    V, F = proxy["V"], proxy["F"]
    tri_n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    views = []
    for view in proxy["scene"].views:
        g = fd.view_geometry(scene_dir, proxy, view)
        maps = g["maps"]
        tri = maps["triangle_id"]
        photo_valid = np.asarray(view.valid).astype(bool)
        v = bd.channels(os.path.join(out_dir, "layers", view.name + ".exr"))["visibility.V"].astype(np.float64)
        img = np.asarray(view.image, np.float64)
        usable = photo_valid & (tri >= 0) & np.isfinite(v) & (v >= 0) & (v <= 1)
        zone, _, _ = fd.proxy_zones(g["valid"], g["cos"])
        views.append(dict(name=view.name, cam=view.camera, tri=tri, bary=maps["barycentric"].astype(np.float64),
                          depth=maps["depth_m"].astype(np.float64), photo_valid=photo_valid, usable=usable,
                          img=img, log_img=np.log(np.maximum(np.where(np.isfinite(img), img, 0.0), 0.0) + EPS),
                          v=v, gt_v=g["gt_v"].astype(np.float64), eval_valid=g["valid"], zone=zone,
                          center=np.asarray(view.camera.center, np.float64)))
    return views, V, F, tri_n


def gather(views, V, F, tri_n):
    """Per view A: the pixels voted on (flat indices), and per other view B the consistent voters:
    (positions in A's list, B's four flat pixel indices, their bilinear weights)."""
    for a in views:
        h, w = a["tri"].shape
        cand = (a["tri"] >= 0) & a["photo_valid"] & np.isfinite(a["img"]).all(-1)
        idx = np.flatnonzero(cand)
        t = a["tri"].ravel()[idx]
        bary = a["bary"].reshape(-1, 3)[idx]
        X = (bary[:, :, None] * V[F[t]]).sum(1)
        n = tri_n[t]
        facing = np.where(((X - a["center"]) * n).sum(1, keepdims=True) < 0, n, -n)
        la = a["log_img"].reshape(-1, 3)[idx]
        a["idx"], a["voters"] = idx, []
        for b in views:
            if b is a:
                continue
            hb, wb = b["tri"].shape
            ok = (facing * (b["center"] - X)).sum(1) > 0
            uv, front = b["cam"].project(X)
            uv = np.asarray(uv)
            ok &= np.asarray(front)
            z = X @ np.asarray(b["cam"].rotation).T[:, 2] + np.asarray(b["cam"].tvec)[2]
            x, y = uv[:, 0] - 0.5, uv[:, 1] - 0.5
            ok &= (x >= 0) & (y >= 0) & (x < wb - 1) & (y < hb - 1)
            x0 = np.clip(np.floor(np.where(ok, x, 0)).astype(np.int64), 0, wb - 2)
            y0 = np.clip(np.floor(np.where(ok, y, 0)).astype(np.int64), 0, hb - 2)
            fx, fy = x - x0, y - y0
            wts = np.stack([(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy], 1)
            pix = np.stack([y0 * wb + x0, y0 * wb + x0 + 1, (y0 + 1) * wb + x0, (y0 + 1) * wb + x0 + 1], 1)
            depth = (wts * b["depth"].ravel()[pix]).sum(1)
            ok &= np.abs(z - depth) <= DEPTH_SLACK * z
            ok &= b["usable"].ravel()[pix].all(1)
            rgb = (wts[:, :, None] * b["img"].reshape(-1, 3)[pix]).sum(1)
            lb = np.log(np.maximum(rgb, 0.0) + EPS)
            ok &= np.abs(lb - la).max(1) <= PHOTO_TOLERANCE
            sel = np.flatnonzero(ok)
            a["voters"].append((sel, pix[sel], wts[sel], views.index(b)))


def voter_sums(a, sources):
    """Per candidate pixel of view a: the sum of its voters' bilinear values from sources[view], and
    the voter count."""
    n = len(a["idx"])
    s, c = np.zeros(n), np.zeros(n)
    for sel, pix, wts, kb in a["voters"]:
        s[sel] += (wts * sources[kb].ravel()[pix]).sum(1)
        c[sel] += 1
    return s, c


def vote(views, sources, own, margin, move="mean", count_own=True, min_voters=1, min_voters_to_shadow=1):
    """One round: per view the voted v (a copy), voters' values from sources[k], own values own[k]."""
    out, stats = [], []
    for k, a in enumerate(views):
        s, c = voter_sums(a, sources)
        mine = own[k].ravel()[a["idx"]]
        mine_ok = (mine >= 0) & (mine <= 1)
        mean = np.where(c > 0, (s + (mine if count_own else 0)) / np.maximum(c + (1 if count_own else 0), 1), 0.5)
        move_px = mine_ok & (c >= max(1, min_voters)) & (np.abs(mean - 0.5) > margin) & ((mean < 0.5) != (mine < 0.5))
        move_px &= (mean >= 0.5) | (c >= min_voters_to_shadow)
        new = own[k].copy().ravel()
        target = mean[move_px] if move == "mean" else np.where(mean[move_px] < 0.5, 0.49, 0.51)
        new[a["idx"][move_px]] = target
        out.append(new.reshape(own[k].shape))
        stats.append(dict(moved=int(move_px.sum()), voters=c, moved_mask=move_px))
    return out, stats


def score(views, vs):
    per, fp, fn = [], 0, 0
    for a, v in zip(views, vs):
        m = a["eval_valid"]
        est, gt = (v < 0.5) & m, (a["gt_v"] < 0.5) & m
        tp, f_p, f_n = int((est & gt).sum()), int((est & ~gt).sum()), int((~est & gt).sum())
        per.append(fd.f1_of(tp, f_p, f_n))
        fp, fn = fp + f_p, fn + f_n
    hard = [k for k, a in enumerate(views) if a["name"] in HARD_VIEWS]
    return dict(f1=float(np.mean(per)), hard=float(np.mean([per[k] for k in hard])) if hard else float("nan"),
                fp=fp, fn=fn, per_view=[round(x, 4) for x in per])


def moved_breakdown(views, before, after):
    """Pixels crossing 1/2 between before and after, on eval's valid pixels: per zone, direction,
    right (agrees with GT afterwards) or wrong."""
    rows = {}
    for a, b0, b1 in zip(views, before, after):
        m = a["eval_valid"] & ((b0 < 0.5) != (b1 < 0.5))
        gt = a["gt_v"] < 0.5
        for zi, zname in enumerate(ZONES):
            zm = m & (a["zone"] == zi)
            for direction, dm in (("to_shadow", b1 < 0.5), ("to_light", b1 >= 0.5)):
                sel = zm & dm
                right = int((sel & (gt == (b1 < 0.5))).sum())
                key = f"{zname} {direction}"
                r = rows.setdefault(key, [0, 0])
                r[0] += right
                r[1] += int(sel.sum()) - right
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("out")
    ap.add_argument("--default-out", help="decompose's default output (final-v vote on) to check the replay against")
    ap.add_argument("--json")
    args = ap.parse_args()
    views, V, F, tri_n = load(args.scene, args.out)
    gather(views, V, F, tri_n)
    report = {}
    base_v = [a["v"] for a in views]
    gt_v = [a["gt_v"] for a in views]

    def row(label, vs, extra=""):
        r = score(views, vs)
        report[label] = r
        print(f"{label:52s} F1 {r['f1']:.5f} | 6-10 {r['hard']:.4f} | FP {r['fp']:5d} FN {r['fn']:5d} {extra}")
        return r

    row("no final-v vote", base_v)
    one, st_one = vote(views, base_v, base_v, 0.1)
    row("final-v vote (decompose's rule, margin 0.1)", one, f"moved {sum(s['moved'] for s in st_one)}")
    if args.default_out:
        diff, total = 0, 0
        for a, v in zip(views, one):
            d = bd.channels(os.path.join(args.default_out, "layers", a["name"] + ".exr"))["visibility.V"]
            m = a["eval_valid"]
            diff += int(((d < 0.5) != (v < 0.5))[m].sum())
            total += int(m.sum())
        print(f"replay vs decompose's final-v vote: {diff} of {total} valid px differ in v < 1/2")
        report["replay_mismatch_px"] = diff
    for margin in (0.05, 0.2, 0.3):
        vs, st = vote(views, base_v, base_v, margin)
        row(f"margin {margin}", vs, f"moved {sum(s['moved'] for s in st)}")
    for mv in (2, 3):
        vs, st = vote(views, base_v, base_v, 0.1, min_voters=mv)
        row(f"at least {mv} other voters", vs, f"moved {sum(s['moved'] for s in st)}")
    vs, st = vote(views, base_v, base_v, 0.1, min_voters_to_shadow=2)
    row("at least 2 other voters to move to shadow", vs, f"moved {sum(s['moved'] for s in st)}")
    # Iterated: each round's voters are the previous round's voted v.
    cur = base_v
    rounds = []
    for r in range(1, 6):
        nxt, st = vote(views, cur, cur, 0.1)
        moved = sum(s["moved"] for s in st)
        rounds.append(moved)
        row(f"iterated, after round {r}", nxt, f"moved this round {moved}")
        cur = nxt
        if moved == 0:
            break
    report["rounds_moved"] = rounds
    # The other views' evidence alone (leave-one-out): what a second pass that let the other views'
    # voted v override the pixel's own would reach at the voted pixels.
    vs, st = vote(views, base_v, base_v, 0.1, count_own=False)
    row("our voters only (leave-one-out), margin 0.1", vs, f"moved {sum(s['moved'] for s in st)}")
    vs, st = vote(views, one, one, 0.1, count_own=False)
    row("... their voted v as voters, after the final-v vote", vs, f"moved {sum(s['moved'] for s in st)}")
    # Wrong pixels after the final-v vote with any consistent voter (what any vote can reach).
    reach = {"FP": [0, 0], "FN": [0, 0]}
    for a, s, v1 in zip(views, st_one, one):
        c = np.zeros(a["v"].size)
        c[a["idx"]] = s["voters"]
        m, gt, est = a["eval_valid"].ravel(), a["gt_v"].ravel() < 0.5, v1.ravel() < 0.5
        for key, wrong in (("FP", m & est & ~gt), ("FN", m & ~est & gt)):
            reach[key][0] += int((wrong & (c > 0)).sum())
            reach[key][1] += int(wrong.sum())
    report["wrong_with_voters"] = reach
    print(f"wrong px after the final-v vote with >= 1 consistent voter: FP {reach['FP'][0]} of {reach['FP'][1]}, "
          f"FN {reach['FN'][0]} of {reach['FN'][1]}")
    # Oracle: the other views' GT v as the voters (own v counted, or not).
    vs, st = vote(views, gt_v, base_v, 0.1)
    row("oracle: GT voters + own v, margin 0.1", vs, f"moved {sum(s['moved'] for s in st)}")
    vs, st = vote(views, gt_v, base_v, 0.1, count_own=False)
    row("oracle: GT voters only, margin 0.1", vs, f"moved {sum(s['moved'] for s in st)}")
    vs2, st = vote(views, gt_v, one, 0.1)
    row("oracle: GT voters + own v after the final-v vote", vs2, f"moved {sum(s['moved'] for s in st)}")
    # Who the one-round vote moves, and whether rightly.
    br = moved_breakdown(views, base_v, one)
    report["moved_breakdown"] = br
    print("pixels the final-v vote moves (eval-valid), right / wrong:")
    for k, (right, wrong) in br.items():
        print(f"  {k:18s} {right:5d} / {wrong:5d}")
    # Voter counts (other views) of the moves, right and wrong, by direction.
    hist = {}
    for a, s in zip(views, st_one):
        moved = s["moved_mask"]
        px = a["idx"][moved]
        keep = a["eval_valid"].ravel()[px]
        px, c = px[keep], s["voters"][moved][keep]
        after = np.asarray(one[views.index(a)]).ravel()[px] < 0.5
        right = after == (a["gt_v"].ravel()[px] < 0.5)
        for n_vot, sh, ok in zip(c.astype(int), after, right):
            key = f"{'to_shadow' if sh else 'to_light'} voters {min(n_vot, 4)}{'+' if n_vot >= 4 else ''}"
            r = hist.setdefault(key, [0, 0])
            r[0 if ok else 1] += 1
    # The wrong moves: do the same voters' GT v agree with the move (then the voters see another
    # point than p: the proxy put X off the surface) or not (then the voters' v is wrong there)?
    cause = {}
    for k, a in enumerate(views):
        s_gt, c = voter_sums(a, gt_v)
        moved = st_one[k]["moved_mask"]
        px = a["idx"][moved]
        keep = a["eval_valid"].ravel()[px]
        after = one[k].ravel()[px] < 0.5
        gt_here = a["gt_v"].ravel()[px] < 0.5
        gt_voters_shadow = (s_gt[moved] / np.maximum(c[moved], 1)) < 0.5
        for sh, g, gv, kk in zip(after, gt_here, gt_voters_shadow, keep):
            if not kk or sh == g:
                continue
            key = f"wrong {'to_shadow' if sh else 'to_light'}: voters' GT {'agrees with the move' if gv == sh else 'is against it'}"
            cause[key] = cause.get(key, 0) + 1
    report["wrong_move_cause"] = cause
    print("wrong moves, by the voters' own GT at their samples:")
    for k in sorted(cause):
        print(f"  {k:60s} {cause[k]:5d}")
    report["moved_by_voters"] = hist
    print("moves by voter count, right / wrong:")
    for k in sorted(hist):
        print(f"  {k:24s} {hist[k][0]:5d} / {hist[k][1]:5d}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=1)


if __name__ == "__main__":
    main()
