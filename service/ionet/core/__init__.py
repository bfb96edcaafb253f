"""Pure-numpy odometry core: shared by the service and the training pipeline.

Nothing under this package imports a web framework or torch.
"""
