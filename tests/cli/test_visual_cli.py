"""`iartec classify visual train|eval` and `iartec camera calibrate` end to end on small synthetic
folders; bad input exits 2 with one clear line."""
import dataclasses
import json

import cv2
import numpy as np
import pytest

from iartec_jax.cli.main import main
from iartec_jax.vision import calibrate, camera, model


def last_json(capsys):
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def texture_folder(root, seed=0):
    rng = np.random.default_rng(seed)
    for c, (blur, tint) in {"grass": (1.0, (60, 150, 50)), "sand": (4.0, (150, 140, 100))}.items():
        (root / c).mkdir(parents=True)
        for k in range(2):
            g = cv2.GaussianBlur(rng.random((200, 220)).astype(np.float32), (0, 0), blur)
            g = (g - g.min()) / (g.max() - g.min())
            cv2.imwrite(str(root / c / f"p{k}.jpg"), (g[..., None] * np.array(tint[::-1])).astype(np.uint8))
    return root


@pytest.mark.parametrize("pipeline", ["fused", "texture"])
def test_visual_train_and_eval(tmp_path, capsys, pipeline):
    data = texture_folder(tmp_path / "data")
    assert main(["classify", "visual", "train", str(data), "--out", str(tmp_path / "vm"), "--views", "6",
                 "--size", "96", "--pipeline", pipeline, "--json"]) == 0
    s = last_json(capsys)
    assert s["classes"] == ["grass", "sand"] and (tmp_path / "vm.npz").exists()
    spec = json.loads((tmp_path / "vm.json").read_text())["spec"]
    assert spec["pipeline"] == pipeline and spec["texture"] == (pipeline == "texture") and spec["stats"] != spec["texture"]
    new = texture_folder(tmp_path / "new", seed=3)
    # with a class folder the model lacks: new terrain, scored by the model's reject option (stored
    # by default), the known folders evaluated as without it
    (new / "mud").mkdir()
    cv2.imwrite(str(new / "mud" / "m.png"), np.full((200, 200), 40, np.uint8))
    assert main(["classify", "visual", "eval", str(tmp_path / "vm.json"), str(new), "--confusion",
                 str(tmp_path / "c.png"), "--json"]) == 0
    e = last_json(capsys)
    assert e["accuracy"] >= 0.8 and set(e["recall"]) == {"grass", "sand"} and e["n_images"] == 4
    assert (tmp_path / "c.png").exists()
    assert s["reject"]["quantile"] == 0.95 and e["new_classes"] == ["mud"] and 0.0 <= e["new_unknown_share"] <= 1.0
    assert 0.0 <= e["unknown_share"] <= 1.0 and set(e["unknown_share_per_class"]) == {"grass", "sand"}
    # a model without a reject option refuses the new folder, before any work
    m = model.load(tmp_path / "vm")
    model.save(dataclasses.replace(m, novelty=None), tmp_path / "plain")
    assert main(["classify", "visual", "eval", str(tmp_path / "plain"), str(new)]) == 2
    assert "mud" in capsys.readouterr().err


def test_visual_bad_input(tmp_path, capsys):
    (tmp_path / "d" / "a").mkdir(parents=True)
    (tmp_path / "d" / "a" / "x.png").write_bytes(b"garbage")
    assert main(["classify", "visual", "train", str(tmp_path / "d"), "--out", str(tmp_path / "m")]) == 2
    assert "x.png: not a readable image" in capsys.readouterr().err
    assert main(["classify", "visual", "eval", str(tmp_path / "none"), str(tmp_path / "d")]) == 2
    assert "cannot read model metadata" in capsys.readouterr().err


def test_camera_calibrate(tmp_path, capsys):
    K = camera.intrinsics(420.0, 420.0, 199.5, 149.5)
    imgs, _ = calibrate.render_views(K, (300, 400), n_views=5, seed=2, supersample=3)
    shots = tmp_path / "shots"
    shots.mkdir()
    for i, im in enumerate(imgs):
        cv2.imwrite(str(shots / f"v{i}.png"), np.round(im * 255).astype(np.uint8))
    cv2.imwrite(str(shots / "blank.png"), np.full((300, 400), 200, np.uint8))
    cal = tmp_path / "cam.json"
    assert main(["camera", "calibrate", str(shots), "--pattern", "9x6", "--square", "0.035", "--out", str(cal),
                 "--json"]) == 0
    s = last_json(capsys)
    assert s["mean_error_px"] <= 0.15 and len(s["used"]) == 5 and s["skipped"] == [str(shots / "blank.png")]
    assert s["K"][0][0] == pytest.approx(420, rel=0.02) and s["out"] == str(cal)
    doc = calibrate.load_calibration(cal)                                  # the written calibration
    np.testing.assert_allclose(doc["K"], s["K"])
    assert doc["image_size"] == (400, 300) and doc["squares"] == [9, 6] and len(doc["used"]) == 5
    assert main(["camera", "calibrate", str(shots / "blank.png"), "--pattern", "9by6", "--out", str(cal)]) == 2
    assert main(["camera", "calibrate", str(shots), "--out", str(tmp_path)]) == 2           # a folder: up front
    assert "is a folder" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["camera", "calibrate", str(tmp_path / "empty"), "--out", str(tmp_path / "c2.json")]) == 2
    assert "empty: no images" in capsys.readouterr().err and not (tmp_path / "c2.json").exists()
    cal.write_text('{"format": "iartec-camera/1", "K": [[1, 0], [0, 1]], "dist": [], "image_size": [4, 3]}')
    with pytest.raises(calibrate.CalibrationError, match="field 'K'"):
        calibrate.load_calibration(cal)


def test_camera_board_prints_and_renders_a_calibratable_board(tmp_path, capsys):
    board, views = tmp_path / "board.png", tmp_path / "views"
    assert main(["camera", "board", "--out", str(board), "--pattern", "7x5", "--px", "40", "--views", str(views),
                 "--n", "4", "--json"]) == 0
    s = last_json(capsys)
    img = cv2.imread(str(board), cv2.IMREAD_GRAYSCALE)
    assert img.shape == (7 * 40, 9 * 40) and s["n_views"] == 4                   # a one-square white margin
    assert cv2.findChessboardCorners(img, (6, 4))[0]
    assert main(["camera", "calibrate", str(views), "--pattern", "7x5", "--out", str(tmp_path / "c.json"),
                 "--json"]) == 0
    assert last_json(capsys)["K"][0][0] == pytest.approx(600, rel=0.03)      # the documented camera
    for argv, msg in ((["--px", "2"], "--px must"), (["--views", str(views)], "not an empty folder"),
                      (["--pattern", "2x9"], "at least 3x3")):
        assert main(["camera", "board", "--out", str(tmp_path / "b2.png"), *argv]) == 2
        assert msg in capsys.readouterr().err
    assert not (tmp_path / "b2.png").exists()


def test_segment_mosaic_and_eval_seg(tmp_path, capsys):
    data = texture_folder(tmp_path / "data")
    assert main(["classify", "visual", "train", str(data), "--out", str(tmp_path / "vm"), "--views", "6",
                 "--size", "96"]) == 0
    assert main(["classify", "visual", "mosaic", str(data), "--n", "2", "--size", "160", "--regions", "2",
                 "--view-size", "96", "--out", str(tmp_path / "mo")]) == 0
    mask = cv2.imread(str(tmp_path / "mo" / "masks" / "000.png"), cv2.IMREAD_UNCHANGED)
    assert mask.shape == (160, 160) and set(np.unique(mask)) <= {0, 1}
    capsys.readouterr()
    assert main(["classify", "visual", "segment", str(tmp_path / "vm"), str(tmp_path / "mo" / "images" / "000.png"),
                 "--out", str(tmp_path / "lab.png"), "--overlay", str(tmp_path / "ov.png"), "--json"]) == 0
    s = last_json(capsys)
    assert abs(sum(s["share"].values()) - 1) < 1e-6
    assert cv2.imread(str(tmp_path / "lab.png"), cv2.IMREAD_UNCHANGED).shape == (160, 160)
    assert main(["classify", "visual", "eval-seg", str(tmp_path / "vm"), str(tmp_path / "mo" / "images"),
                 str(tmp_path / "mo" / "masks"), "--json"]) == 0
    e = last_json(capsys)
    assert set(e["precision"]) == {"grass", "sand"} and e["accuracy"] >= 0.7
    cv2.imwrite(str(tmp_path / "mo" / "masks" / "001.png"), np.full((160, 160), 9, np.uint8))
    assert main(["classify", "visual", "eval-seg", str(tmp_path / "vm"), str(tmp_path / "mo" / "images"),
                 str(tmp_path / "mo" / "masks")]) == 2
    assert "pixel value(s) [9]" in capsys.readouterr().err
    (tmp_path / "mo" / "masks" / "001.png").unlink()          # a missing mask: our line, no OpenCV warning
    assert main(["classify", "visual", "eval-seg", str(tmp_path / "vm"), str(tmp_path / "mo" / "images"),
                 str(tmp_path / "mo" / "masks")]) == 2
    err = capsys.readouterr().err
    assert "001.png: missing mask for" in err and "WARN" not in err
