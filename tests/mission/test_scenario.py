import json

import pytest

from iartec_jax.mission import scenario


def _write(tmp_path, **kw):
    d = dict(terrains=["tile", "grass"], map=[[0, 0, 1], [0, 1, 1]], cell=1.0, origin=[0, 0], start=[0.5, 0.5, 0.0],
             goal=[2.5, 1.5])
    d.update(kw)
    for k in [k for k, v in d.items() if v is None]:
        d.pop(k)
    p = tmp_path / "w.json"
    p.write_text(json.dumps(d))
    return p


def test_loads_a_mission_world(tmp_path):
    m = scenario.load_mission(_write(tmp_path, mtcn={"grass": 1, "tile": 0.3}, unknown="avoid"))
    assert m.names == ("tile", "grass") and m.mtcn == {"grass": 1.0, "tile": 0.3} and m.unknown == "avoid"
    assert m.grid.shape == (8, 12)
    assert all(p.endswith((".jpg", ".png")) for p in m.textures)
    assert scenario.load_mission(_write(tmp_path)).mtcn is None          # learned


@pytest.mark.parametrize("kw, msg", [
    (dict(start=[9.0, 0.5, 0.0]), "start"),
    (dict(goal=[0.5, -3.0]), "goal"),
    (dict(goal=[0.6, 0.5]), "goal"),
    (dict(start=[0.5, 0.5]), "start"),
    (dict(mtcn={"mud": 1.0}), "mtcn.mud"),
    (dict(mtcn={"grass": 2.0}), "mtcn.grass"),
    (dict(unknown="guess"), "unknown"),
    (dict(terrains=["tile", {"name": "wet", "soil": "clayey_soil"}]), "texture"),
    (dict(terrains=["tile", {"name": "wet", "soil": "clayey_soil", "texture": "nope.png"}]), "nope.png"),
    (dict(goal=None), "goal"),
    (dict(colour="red"), "colour"),
    (dict(map=[[0, 0], [0]]), "map"),
])
def test_bad_fields_name_file_and_field(tmp_path, kw, msg):
    p = _write(tmp_path, **kw)
    with pytest.raises(scenario.MissionError) as e:
        scenario.load_mission(p)
    assert str(p) in str(e.value) and msg in str(e.value)


def test_user_texture_relative_to_the_world_file(tmp_path):
    import cv2
    import numpy as np

    cv2.imwrite(str(tmp_path / "mud.png"), np.full((64, 64, 3), 90, np.uint8))
    m = scenario.load_mission(_write(tmp_path, terrains=["tile", {"name": "mud", "soil": "clayey_soil",
                                                                   "texture": "mud.png", "texture_size": 0.5}]))
    assert m.textures[1] == str(tmp_path / "mud.png") and m.texture_sizes[1] == 0.5


def test_random_missions_have_every_class():
    m = scenario.random_mission(3)
    import numpy as np

    assert set(np.unique(np.asarray(m.world.classes))) == set(range(5))
    assert np.hypot(m.goal[0] - m.start[0], m.goal[1] - m.start[1]) >= 4.5
