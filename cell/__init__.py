"""The YuMi assembly cell in MuJoCo: layout, scene, reachability and rerun logging of the scene."""
