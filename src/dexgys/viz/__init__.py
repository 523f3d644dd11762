"""Pictures of hands, objects and grasps."""
