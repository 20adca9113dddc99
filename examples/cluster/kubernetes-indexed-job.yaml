# Grade a class on Kubernetes: an Indexed Job runs 4 shards in parallel (JOB_COMPLETION_INDEX picks
# the shard via --shard auto/4), then a second Job merges them. The image is any Debian/Ubuntu
# image with the kit installed (`make install`) and bubblewrap; /data is a shared volume holding
# /data/submissions. Apply the merge Job after the grading Job completes:
#   kubectl apply -f kubernetes-indexed-job.yaml --selector=step=grade
#   kubectl wait --for=condition=complete job/kinegrade-grade --timeout=2h
#   kubectl apply -f kubernetes-indexed-job.yaml --selector=step=merge
apiVersion: batch/v1
kind: Job
metadata:
  name: kinegrade-grade
  labels:
    step: grade
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4
  backoffLimit: 4
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: grade
          image: registry.example.org/course/kinegrade:latest
          command: ["/bin/sh", "-c"]
          args:
            - kinegrade grade /data/submissions --shard auto/4 --out /data/grades/shard-$(JOB_COMPLETION_INDEX) --jobs 2
          env:
            - name: KINEGRADE_SECRET
              valueFrom:
                secretKeyRef:
                  name: kinegrade
                  key: secret
          securityContext:
            privileged: false
            capabilities:
              add: ["SYS_ADMIN"]   # lets bubblewrap create namespaces inside the container
          resources:
            requests: {cpu: "2", memory: 4Gi}
            limits: {cpu: "2", memory: 6Gi}
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: kinegrade-data
---
apiVersion: batch/v1
kind: Job
metadata:
  name: kinegrade-merge
  labels:
    step: merge
spec:
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: registry.example.org/course/kinegrade:latest
          command: ["/bin/sh", "-c"]
          args:
            - kinegrade merge /data/grades/shard-0 /data/grades/shard-1 /data/grades/shard-2 /data/grades/shard-3 --out /data/grades/class
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: kinegrade-data
