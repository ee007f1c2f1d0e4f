"""MJCF models of the bench: hexapod table, test bench, cords, load cells, scene, twin."""
