"""Link-tree models: the :class:`Model` pytree, the scene and the TOML loaders."""

from ._load import load_model, model_from_table, model_to_dict, resolve_model_path
from ._model import Model, to_device, topology
from ._scene import Scene, load_scene, scene_from_table

__all__ = ["Model", "Scene", "load_model", "load_scene", "model_from_table", "model_to_dict",
           "resolve_model_path", "scene_from_table", "to_device", "topology"]
