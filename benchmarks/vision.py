"""Vision benchmark: U-SURF descriptors (JAX) against OpenCV SIFT `compute` on the same 250 grid
keypoints of 448 × 448 grey images, one core and all cores, in this run.

Reports descriptors/s for both, the speed-up, and ms per image for our descriptors alone and for
descriptors + word assignment (150 words) + histogram + a linear decision (the per-image cost of
classification once a model exists). Then the spectral texture (`vision.texture`, 36 log-Gabor
energies from the power spectrum) against the same 36 filters applied with OpenCV (`cv2.dft`,
`mulSpectrums`, `idft` per filter, mean squared response), with the largest relative difference of
the energies. Usage: python benchmarks/vision.py [--json] [--quick]
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import time

import cv2
import jax
import jax.numpy as jnp
import numpy as np

from iartec_jax.vision import bow, surf, texture

SIZE, N_KP, SCALE, WORDS = 448, 250, 2.0, 150


def images(n, seed=0):
    rng = np.random.default_rng(seed)
    out = [cv2.GaussianBlur(rng.random((SIZE, SIZE)).astype(np.float32), (0, 0), 1.5) for _ in range(n)]
    return np.stack([(o - o.min()) / (o.max() - o.min()) for o in out]).astype(np.float32)


def bench(fn, reps):
    fn()
    t = time.perf_counter()
    for _ in range(reps):
        fn()
    return (time.perf_counter() - t) / reps


def main(argv=None):
    ap = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    reps = 3 if a.quick else 10
    B = 8
    imgs = images(B)
    kp = surf.grid_keypoints((SIZE, SIZE), N_KP, SCALE)
    n_kp = len(kp)
    info = dict(machine=platform.machine(), cpu_count=os.cpu_count(), jax=jax.__version__, opencv=cv2.__version__)
    print(f"machine: {info['machine']}, {info['cpu_count']} cores, jax {info['jax']}, OpenCV {info['opencv']}; "
          f"{SIZE}² images, {n_kp} grid keypoints, scale {SCALE}")
    sift = cv2.SIFT_create()
    u8 = (imgs * 255).astype(np.uint8)
    cv_kp = [cv2.KeyPoint(float(x), float(y), 2 * 10 * SCALE) for x, y in kp]
    res = {}
    for threads in (1, os.cpu_count() or 1):
        cv2.setNumThreads(threads)
        t_sift = bench(lambda: [sift.compute(im, cv_kp) for im in u8], reps) / B
        res[f"sift_ms_per_image_{threads}t"] = 1e3 * t_sift
    one = jax.jit(lambda im: surf.descriptors(im[None], kp, SCALE)[0])
    batch = jax.jit(lambda ims: surf.descriptors(ims, kp, SCALE))
    t_one = bench(lambda: one(imgs[0]).block_until_ready(), reps * 3)
    t_batch = bench(lambda: batch(imgs).block_until_ready(), reps) / B
    rng = np.random.default_rng(1)
    C = jnp.asarray(rng.standard_normal((WORDS, 64)).astype(np.float32))
    W = jnp.asarray(rng.standard_normal((5, WORDS)).astype(np.float32))

    @jax.jit
    def classify(im):
        d = surf.descriptors(im[None], kp, SCALE)[0]
        h = bow.histograms(bow.assign(C, d)[None], WORDS)[0]
        return jnp.argmax(W @ h)

    t_cls = bench(lambda: classify(imgs[0]).block_until_ready(), reps * 3)
    tex = texture_rows(imgs, reps)
    sift1 = res["sift_ms_per_image_1t"] / 1e3
    out = dict(info=info, n_keypoints=n_kp, ms_per_image=1e3 * t_cls, descriptor_ms_per_image=1e3 * t_one,
               descriptor_ms_per_image_batched=1e3 * t_batch, descriptors_per_s=n_kp / t_batch,
               sift_descriptors_per_s=n_kp / sift1, descriptor_speedup_vs_sift=sift1 / t_one,
               descriptor_speedup_vs_sift_batched=sift1 / t_batch, **res, **tex)
    print(f"SIFT compute: {res['sift_ms_per_image_1t']:.1f} ms/image (1 thread), "
          f"{res[f'sift_ms_per_image_{os.cpu_count() or 1}t']:.1f} ms ({os.cpu_count()} threads)")
    print(f"U-SURF (ours): {1e3 * t_one:.2f} ms/image one at a time, {1e3 * t_batch:.2f} ms/image in batches of {B} "
          f"→ speed-up vs SIFT (1 thread) {sift1 / t_one:.1f}× / {sift1 / t_batch:.1f}×")
    print(f"classification (descriptors + {WORDS} words + histogram + linear SVM): {1e3 * t_cls:.2f} ms/image")
    print(f"spectral texture (ours, {len(imgs)} images a batch): {tex['texture_ms_per_image']:.2f} ms/image; the same "
          f"36 filters by OpenCV dft/mulSpectrums/idft: {tex['texture_opencv_ms_per_image']:.1f} ms/image → "
          f"{tex['texture_speedup_vs_opencv']:.1f}×; energies agree to {tex['texture_max_rel_diff']:.1e} (relative)")
    if a.json:
        print(json.dumps(out, separators=(",", ":")))
    return out


def texture_rows(imgs, reps) -> dict:
    """Our texture energies (batched, jitted) vs OpenCV filtering with the same 36 transfer
    functions in the full frequency plane (the Nyquist row and column left out, as ours)."""
    H, W = imgs.shape[1:]
    t_ours = bench(lambda: texture.texture_features(imgs, batch=len(imgs)), reps) / len(imgs)
    g = np.asarray(texture.normalised_grey(imgs))
    G = texture.log_gabor(np.fft.fftfreq(H)[:, None], np.fft.fftfreq(W)[None, :]).astype(np.float32)
    filters = [np.dstack([G[..., k], np.zeros((H, W), np.float32)]) for k in range(G.shape[-1])]   # OpenCV's 2 channels

    def opencv():
        out = []
        for im in g:
            X = cv2.dft(im, flags=cv2.DFT_COMPLEX_OUTPUT)
            out.append([np.mean(cv2.magnitude(*cv2.split(cv2.idft(cv2.mulSpectrums(X, G, 0), flags=cv2.DFT_SCALE)))
                                ** 2) for G in filters])
        return np.array(out)

    t_cv = bench(opencv, max(1, reps // 3)) / len(imgs)
    ref = opencv().reshape(len(imgs), len(texture.WAVELENGTHS), -1)
    E = np.asarray(texture.energies(imgs))
    rel = float(np.max(np.abs(E - ref) / np.maximum(ref, 1e-12 + 1e-6 * ref.max())))
    return dict(texture_ms_per_image=1e3 * t_ours, texture_opencv_ms_per_image=1e3 * t_cv,
                texture_speedup_vs_opencv=t_cv / t_ours, texture_max_rel_diff=rel)


if __name__ == "__main__":
    main()
