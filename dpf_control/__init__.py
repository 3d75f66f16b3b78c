"""Dynamic path following control of a wheeled mobile robot (Yun and Sarkar)."""
