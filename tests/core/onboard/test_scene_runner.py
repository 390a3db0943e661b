"""The onboard scene runner refuses, at load, a graph whose inputs are not the ones this runtime builds
(a bundle trained before the lane pieces were shared), naming both lists."""

from __future__ import annotations

import pytest

from core.errors import BundleError

torch = pytest.importorskip("torch")


class _OldScene(torch.nn.Module):
    def forward(self, history, agents, agent_mask, lanes, lane_mask):  # noqa: ANN001, ANN201
        return lanes.sum(dim=(1, 2, 3)) + history.sum(dim=(1, 2)), agent_mask + lane_mask.sum()


def test_a_scene_graph_with_the_old_inputs_is_refused_at_load():
    from core.models.neural.onnx_export import export_module
    from core.onboard.runners import OnnxScene

    names = ["history", "agents", "agent_mask", "lanes", "lane_mask"]
    example = (torch.rand(2, 20, 6), torch.rand(2, 8, 20, 11), torch.ones(2, 8), torch.rand(2, 24, 8, 12),
               torch.ones(2, 24))
    graph = export_module(_OldScene(), example, names, ["modes", "probabilities"])
    signature = {"outputs": [{"name": "modes", "step_s": 0.1}]}
    with pytest.raises(BundleError, match="retrain") as err:
        OnnxScene("scene", graph, signature, {"config": {}})
    assert "lanes" in err.value.where["graph"] and "pieces" in err.value.where["runtime"]
