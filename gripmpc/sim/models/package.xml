<?xml version="1.0"?>
<!-- Makes package://gripmpc/<file>.sdf resolve to this folder (gripmpc.sim.scene.configure_parser). -->
<package format="2">
  <name>gripmpc</name>
  <version>0.1.0</version>
  <description>Model files of the gripmpc handover scene: giver gripper, baton, taker hand.</description>
  <maintainer email="gripmpc@example.invalid">gripmpc developers</maintainer>
  <license>MIT</license>
</package>
