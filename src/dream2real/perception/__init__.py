"""Scene understanding: scan -> SceneModel (segmentation, association, labels, geometry, visual models)."""
