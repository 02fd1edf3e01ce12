"""Characters from mocap in MuJoCo: a skeleton model drawn from a character's joints."""
