# penumbra on Kubernetes: one render split over an Indexed Job, then a merge Job.
#
# Pod K of the render Job renders share K of the passes (`--part K/N`, K from
# JOB_COMPLETION_INDEX) into its film file on a shared volume; the merge Job sums the
# parts into the image. Kubernetes has no dependency between Jobs: apply the render Job,
# wait for it, then apply the merge Job:
#
#   kubectl apply -f kubernetes.yaml -l step=render
#   kubectl wait --for=condition=complete --timeout=24h job/penumbra-render
#   kubectl apply -f kubernetes.yaml -l step=merge
#   kubectl wait --for=condition=complete job/penumbra-merge
#
# What to adapt: the image (one holding the penumbra binary, the same version in every
# pod: `cargo build --release --no-default-features` builds it without the previewer),
# the claim (ReadWriteMany, holding the scene folder under /work/scene), N in
# `completions`, `parallelism` and `--part`, the samples, and the cores per pod. The film
# files record the scene's SHA-256: a pod that read another version of the scene is
# refused by the merge, by name.
apiVersion: batch/v1
kind: Job
metadata:
  name: penumbra-render
  labels: { step: render }
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: render
          image: registry.example.com/penumbra:0.1.0
          resources: { requests: { cpu: "4" }, limits: { cpu: "4" } }
          command: ["/bin/sh", "-c"]
          args:
            - >-
              mkdir -p /work/parts &&
              exec penumbra render /work/scene/demo.toml --samples 1024 --threads 4
              --part "$JOB_COMPLETION_INDEX/8"
              --film "/work/parts/part-$(printf %04d "$JOB_COMPLETION_INDEX").pfilm"
          volumeMounts: [{ name: work, mountPath: /work }]
      volumes:
        - name: work
          persistentVolumeClaim: { claimName: penumbra-work }
---
apiVersion: batch/v1
kind: Job
metadata:
  name: penumbra-merge
  labels: { step: merge }
spec:
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: registry.example.com/penumbra:0.1.0
          command: ["/bin/sh", "-c"]
          args: ["exec penumbra merge /work/parts/part-*.pfilm -o /work/final.png"]
          volumeMounts: [{ name: work, mountPath: /work }]
      volumes:
        - name: work
          persistentVolumeClaim: { claimName: penumbra-work }
