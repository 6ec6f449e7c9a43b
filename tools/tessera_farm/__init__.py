"""Tessera's farm: a .blend's frame range over worker processes, ``tessera render FILE.blend
--frames A-B`` (or the ``tessera-farm`` command):

    job            the command: the job's manifest, its chunks followed to the end, its report
    clusters       where the chunks run: this process, a Dask LocalCluster, a running cluster, SLURM
    capacity       how many local workers the cores and the memory hold
    task           one chunk on a worker: skip what is done, clean up after a dead attempt
    child          a worker's render child: started, asked, stopped
    render_server  the render child itself (the only module here that imports bpy)
    resume         what a resumed job keeps
    progress       the progress line

Frames are rendered and written by tessera_tools.render_frames, as a single-frame render
writes them, so frame N of a job is frame N rendered alone.
"""
