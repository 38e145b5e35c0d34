"""The world layer: the plant (rpr_sim.world.plant), its integrator, the contact models and the
reference trajectories. Pure Python over the model: no rclpy, no message types."""
