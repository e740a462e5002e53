"""Motion data: loaders (AMASS, ASF/AMC, BVH), retargeting onto the humanoid, the library file and sampler,
and the quality report. Pure numpy/torch: nothing here touches the simulator."""
