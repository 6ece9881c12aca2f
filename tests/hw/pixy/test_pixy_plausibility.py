"""Corrupted camera data never reaches the estimate: blocks outside the image or the
signatures are left out, and counted (issue 12, part 5)."""

def test_pixy_blocks_outside_the_image_or_signatures_are_left_out():
    from mssr_drake.hw.pixy import Block, PixyCamera

    class Driver:
        frames = [[[Block(1, 160, 100, 10, 10), Block(0, 160, 100, 10, 10),
                    Block(9, 160, 100, 10, 10), Block(2, 400, 100, 10, 10),
                    Block(3, 100, 250, 10, 10), Block(4, 100, 100, 0, 10),
                    Block(5, 100, 100, 10, 300)]]]

        class stream:
            bad_checksum = zero_words = 0

        def poll(self):
            return self.frames.pop(0) if self.frames else []

    camera = PixyCamera(driver=Driver(), period=0.02)
    context = camera.CreateDefaultContext()
    from pydrake.systems.analysis import Simulator
    Simulator(camera, context).AdvanceTo(0.05)
    m = camera.GetOutputPort("bearings").Eval(context)
    assert m.ids.tolist() == [0] and camera.implausible == 6
